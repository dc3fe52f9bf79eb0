//! Cached shadow cascades: a cascade's map is drawn for a sun direction and an anchor snapped
//! to whole steps, and kept while the sun moves less than a shadow would show.
//!
//! - **The camera moves:** the map scrolls. Its texels are fixed to the world (see
//!   `shadow_job`), so when the camera crosses a step only the strip the map gains is drawn,
//!   a sixteenth of it, into the map that is sampled.
//! - **The sun turns** (or the camera moves far along it): a new map is drawn into the
//!   cascade's second layer one band a frame while the old one still serves and scrolls, then
//!   the two swap. No frame pays for a whole map unless the old one cannot serve at all (the
//!   first frame, a jump, a reload).
//!
//! Terrain and trees are static, so a map drawn for a key is exact for as long as it is kept:
//! what changes between refreshes is only which map is sampled, never what it holds.

use super::shadow::SHADOW_SIZE;
use super::shadow_job::ShadowJob;
use crate::lightfield::views::view_basis;
use glam::{DMat4, DVec3};

/// Anchor steps per side of a map: it moves when the camera crosses one.
const STEPS: u32 = 16;
const STEPS_PER_SIDE: f64 = STEPS as f64;
/// Texels a step moves the map by: whole ones, so that a scrolled map's texels stay put.
const TEXELS_PER_STEP: u32 = SHADOW_SIZE / STEPS;
/// The most steps a map scrolls in one frame; a camera that jumps farther gets a new map.
const SCROLL_STEPS: i64 = 4;
/// The tallest caster the sun's tolerance is sized for, metres, unless the scene says
/// (`CascadeKey::casting_up_to`): its shadow moves less than half a texel between refreshes.
const TALLEST_CASTER_M: f64 = 40.0;
/// How far (in steps, and in sun tolerances) a kept map may lag the frame while its successor
/// is drawn; beyond that it is redrawn at once.
const LAG_STEPS: f64 = 2.0;
const LAG_TOLERANCES: f64 = 4.0;
/// How far ahead of the camera (in steps) a successor may be drawn: where the camera will be
/// when the refresh ends, but no farther than a map that still covers the frame (its anchor
/// rounds to within `LAG_STEPS`).
const LEAD_STEPS: f64 = LAG_STEPS - 0.5;

/// The square around a map's centre point (the one it was wanted for, not its anchor) that any
/// map of that frame holds, kept or fresh, as a half side in the map's clip units: the map less
/// the lag a kept map may have and the filter's reach. Sampling a cascade only there puts its
/// edge where the camera is, not where the map last moved to, so that the edge glides with the
/// camera instead of jumping at each refresh.
pub fn held_half_side() -> f64 {
    let lag = 2.0 * (LAG_STEPS + 0.5) / STEPS_PER_SIDE;
    let filter = 4.0 / f64::from(SHADOW_SIZE);
    1.0 - lag - filter
}

/// What a cascade's map holds: where it is and which sun it was drawn for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeKey {
    /// World point at the map's centre, its sun-frame coordinates whole steps.
    pub anchor: DVec3,
    /// Unit vector towards the sun the map was drawn for (kept above the horizon).
    pub sun: DVec3,
    /// Side of the map, metres.
    pub extent_m: f64,
    /// Depth is [0, 1] from `depth_m` towards the sun to `depth_m` away from it.
    pub depth_m: f64,
    /// The world point the key was wanted for (the map is centred on it, to a step).
    pub seen_from: DVec3,
    /// The tallest caster, metres: the sun's tolerance keeps its shadow within half a texel.
    pub tallest_m: f64,
}

impl CascadeKey {
    /// The key a map centred on world point `camera` wants, with the sun towards `sun`.
    pub fn wanted(camera: DVec3, sun: DVec3, extent_m: f64, depth_m: f64) -> Self {
        let sun = DVec3::new(sun.x, sun.y, sun.z.max(1e-3)).normalize();
        let mut key = CascadeKey { anchor: DVec3::ZERO, sun, extent_m, depth_m, seen_from: camera, tallest_m: TALLEST_CASTER_M };
        key.anchor = key.anchor_for(camera);
        key
    }

    /// The same key for a scene whose casters are at most `tallest_m` tall (at least 1 m):
    /// lower trees let the sun turn farther before their shadows move half a texel.
    pub fn casting_up_to(self, tallest_m: f64) -> Self {
        CascadeKey { tallest_m: tallest_m.max(1.0), ..self }
    }

    /// The anchor this key's sun frame snaps `camera` to: whole steps across the map, and
    /// coarse ones along the sun, where the depth range has margin to spare.
    fn anchor_for(&self, camera: DVec3) -> DVec3 {
        let basis = view_basis(self.sun);
        let (step, depth_step) = (self.step_m(), self.depth_step_m());
        let snap = |v: f64, s: f64| (v / s).round() * s;
        basis.right * snap(camera.dot(basis.right), step)
            + basis.up * snap(camera.dot(basis.up), step)
            + basis.back * snap(camera.dot(basis.back), depth_step)
    }

    fn step_m(&self) -> f64 {
        self.extent_m / STEPS_PER_SIDE
    }

    fn depth_step_m(&self) -> f64 {
        self.depth_m / 4.0
    }

    /// Camera-relative world → the map's clip space, for a camera at world `camera`.
    pub fn view_proj(&self, camera: DVec3) -> DMat4 {
        let basis = view_basis(self.sun);
        let rel = self.anchor - camera;
        let view = DMat4::look_to_rh(rel + basis.back * self.depth_m, -basis.back, basis.up);
        let half = self.extent_m * 0.5;
        DMat4::orthographic_rh(-half, half, -half, half, 0.0, 2.0 * self.depth_m) * view
    }

    /// The world box holding the map's footprint between heights `z_lo` and `z_hi`: its
    /// square moved along the sun onto both.
    pub fn ground_box(&self, z_lo: f64, z_hi: f64) -> (DVec3, DVec3) {
        let basis = view_basis(self.sun);
        let half = self.extent_m * 0.5;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            let corner = self.anchor + (basis.right * sx + basis.up * sy) * half;
            for z in [z_lo, z_hi] {
                let p = corner + self.sun * ((z - corner.z) / self.sun.z);
                (lo, hi) = (lo.min(p), hi.max(p));
            }
        }
        (lo, hi)
    }

    /// Metres per texel.
    pub fn texel_m(&self) -> f64 {
        self.extent_m / f64::from(SHADOW_SIZE)
    }

    /// The sun's turn (radians) under which the shadow of the tallest caster moves less than
    /// half a texel: it moves by h·δ / sin²(elevation) on the ground.
    fn sun_tolerance(&self) -> f64 {
        let sin_e = self.sun.z.clamp(1e-3, 1.0);
        0.5 * self.texel_m() * sin_e * sin_e / self.tallest_m
    }

    fn same_frame(&self, other: &CascadeKey) -> bool {
        self.extent_m == other.extent_m && self.depth_m == other.depth_m
    }

    /// The key wanted where a camera moving `per_frame` (metres a frame) will be `frames`
    /// frames on, at most `LEAD_STEPS` steps ahead.
    pub fn ahead(&self, per_frame: DVec3, frames: u32) -> CascadeKey {
        let lead = per_frame * f64::from(frames);
        let most = LEAD_STEPS * self.step_m();
        let lead = if lead.length() > most { lead * (most / lead.length()) } else { lead };
        CascadeKey::wanted(self.seen_from + lead, self.sun, self.extent_m, self.depth_m).casting_up_to(self.tallest_m)
    }

    /// The bands (at most `most`) to spread a refresh over for a camera moving `per_frame`
    /// metres a frame: few enough that the camera moves no more than `ahead` can lead it by,
    /// and a step more, while the refresh is drawn. The successor then swaps in at most a step
    /// behind the camera, which a kept map may be (the scrolls catch it up), and the frames
    /// the scrolls take from the bands leave it under the lag `covers` allows.
    pub fn refresh_bands(&self, per_frame: DVec3, most: u32) -> u32 {
        let frames = (LEAD_STEPS + 1.0) * self.step_m() / per_frame.length().max(1e-9);
        (frames.floor().min(f64::from(most)) as u32).max(1)
    }

    /// Whether a map drawn for `self` is the one a frame wanting `wanted` would draw. The
    /// camera is snapped in this map's own frame: a sun that turns within the tolerance must
    /// not move the anchor by rounding.
    #[cfg(test)]
    pub fn serves(&self, wanted: &CascadeKey) -> bool {
        self.fresh_for(wanted) && self.lag_steps(wanted) == (0, 0)
    }

    /// Whether a map drawn for `self` holds the shadows a frame wanting `wanted` would draw,
    /// once scrolled over to it: the same sun, to the tolerance, and the same depth range.
    /// The depth ranges are compared along `wanted`'s sun, where its own anchor was snapped:
    /// far from the world's origin a small turn of the sun moves a point's coordinate along
    /// it by much of a step, and in `self`'s frame `wanted` could seem to want a new range
    /// that a map drawn for it would not have.
    fn fresh_for(&self, wanted: &CascadeKey) -> bool {
        let depth_moved = ((wanted.anchor - self.anchor).dot(view_basis(wanted.sun).back) / self.depth_step_m()).round() != 0.0;
        self.same_frame(wanted) && !depth_moved && self.sun.angle_between(wanted.sun) <= self.sun_tolerance()
    }

    /// Whether a map drawn for `self` may still be sampled by a frame wanting `wanted` while
    /// its successor is drawn: a step or two behind the camera and a little behind the sun.
    pub fn covers(&self, wanted: &CascadeKey) -> bool {
        // Across the sun the map's coverage lags, per axis of its square as `held_half_side`
        // allows for; along it only the depth range's margin does, which holds a step of it.
        let (x, y) = self.lag_steps(wanted);
        self.may_keep(wanted) && x.abs().max(y.abs()) as f64 <= LAG_STEPS
    }

    /// Whether a map drawn for `self` can be scrolled, this frame, into one that `wanted` may
    /// sample: scrolled along its farther-behind axis, it lags no more than `covers` allows.
    fn can_follow(&self, wanted: &CascadeKey) -> bool {
        let (x, y) = self.lag_steps(wanted);
        self.may_keep(wanted) && x.abs().max(y.abs()) <= SCROLL_STEPS && x.abs().min(y.abs()) as f64 <= LAG_STEPS
    }

    /// The sun and the depth range of a kept map: a little behind the sun, and a step along it.
    fn may_keep(&self, wanted: &CascadeKey) -> bool {
        self.same_frame(wanted) && self.depth_lag(wanted).abs() <= 1 && self.sun.angle_between(wanted.sun) <= LAG_TOLERANCES * self.sun_tolerance()
    }

    /// How many steps (right, up) of this map's own frame the anchor `wanted` would have lies
    /// from this map's.
    pub fn lag_steps(&self, wanted: &CascadeKey) -> (i64, i64) {
        self.across_steps(self.anchor_for(wanted.seen_from) - self.anchor)
    }

    /// Vector `v`'s components across this map's sun (right, up), in whole steps.
    fn across_steps(&self, v: DVec3) -> (i64, i64) {
        let basis = view_basis(self.sun);
        let steps = |d: f64| (d / self.step_m()).round() as i64;
        (steps(v.dot(basis.right)), steps(v.dot(basis.up)))
    }

    /// The same along the sun, in depth steps.
    fn depth_lag(&self, wanted: &CascadeKey) -> i64 {
        let lag = self.anchor_for(wanted.seen_from) - self.anchor;
        (lag.dot(view_basis(self.sun).back) / self.depth_step_m()).round() as i64
    }

    /// Where the window's top left texel lies on the texture (columns, rows): the map's
    /// texels are fixed to the world, column c holding the points `c` texels right of the
    /// sun frame's origin (modulo the map's size), row r those `r` texels down from it.
    pub fn texel_offset(&self) -> (u32, u32) {
        let (x, y) = self.across_steps(self.anchor);
        let texels = |s: i64| (s * i64::from(TEXELS_PER_STEP)).rem_euclid(i64::from(SHADOW_SIZE)) as u32;
        (texels(x), texels(-y))
    }

    /// Camera-relative world → the texture's clip space: `view_proj` moved by the window's
    /// offset, past the texture's edge where the window wraps (the sampler repeats there).
    pub fn texture_view_proj(&self, camera: DVec3) -> DMat4 {
        let (x, y) = self.texel_offset();
        let n = f64::from(SHADOW_SIZE);
        DMat4::from_translation(DVec3::new(2.0 * f64::from(x) / n, -2.0 * f64::from(y) / n, 0.0)) * self.view_proj(camera)
    }

    /// The job that scrolls a map drawn for `self` towards `wanted` along the axis it lags
    /// most on: the strip it gains there, and the key it then holds.
    fn scroll(&self, layer: u32, wanted: &CascadeKey) -> ShadowJob {
        let (x, y) = self.lag_steps(wanted);
        let basis = view_basis(self.sun);
        let mut key = CascadeKey { seen_from: wanted.seen_from, ..*self };
        let n = SHADOW_SIZE;
        let rect = if x.abs() >= y.abs() {
            key.anchor += basis.right * (x as f64 * self.step_m());
            let w = x.unsigned_abs() as u32 * TEXELS_PER_STEP;
            [if x > 0 { n - w } else { 0 }, 0, w, n]
        } else {
            key.anchor += basis.up * (y as f64 * self.step_m());
            let h = y.unsigned_abs() as u32 * TEXELS_PER_STEP;
            [0, if y > 0 { 0 } else { n - h }, n, h]
        };
        ShadowJob { layer, key, rect, clears_layer: false }
    }
}

/// One cascade's two layers: the map sampled, and the one being drawn.
#[derive(Debug, Clone, Default)]
pub struct CascadeCache {
    /// Which layer of the pair is sampled, and what it holds.
    front: Option<(u32, CascadeKey)>,
    /// The successor being drawn into the other layer, its next band and its bands' edges
    /// (window rows, top down).
    pending: Option<(CascadeKey, u32, Vec<u32>)>,
    /// Whether the last frame scrolled the front map: with a successor under way, the two take
    /// turns unless the map falls behind.
    scrolled_last: bool,
}

impl CascadeCache {
    /// The map to sample this frame: (layer of the pair, 0 or 1, and its key).
    pub fn front(&self) -> Option<(u32, CascadeKey)> {
        self.front
    }

    /// Forgets both maps (the scene, its shaders or its tree mode changed).
    pub fn invalidate(&mut self) {
        *self = CascadeCache::default();
    }

    /// `advance_planned` with equal bands.
    #[cfg(test)]
    pub fn advance(&mut self, wanted: &CascadeKey, lead: &CascadeKey, bands: u32) -> Option<ShadowJob> {
        self.advance_planned(wanted, lead, bands, |_, of| super::shadow_job::even_edges(of))
    }

    /// Decides this frame's drawing for a frame wanting `wanted`, with refreshes spread over
    /// `bands` frames; the returned layer is of the pair (0 or 1). After it, [`front`] is the
    /// map to sample this frame (a scroll, or a refresh's last band, takes effect at once).
    /// `lead` is the key wanted where the camera will be when a refresh begun now ends
    /// (`CascadeKey::ahead`; `wanted` itself for a camera at rest): a successor is begun as
    /// soon as the map would not serve there, and drawn for there, so that a moving camera
    /// finds it ready. `plan` lays a refresh's bands out when one begins: given its key and
    /// its number of bands, their edges in window rows, top down, from 0 to `SHADOW_SIZE`
    /// (`shadow_job::balanced_edges`).
    pub fn advance_planned(&mut self, wanted: &CascadeKey, lead: &CascadeKey, bands: u32, plan: impl FnOnce(&CascadeKey, u32) -> Vec<u32>) -> Option<ShadowJob> {
        let bands = bands.max(1);
        let Some((layer, front)) = self.front.filter(|(_, key)| key.can_follow(wanted)) else {
            let layer = self.front.map_or(0, |(l, _)| 1 - l);
            *self = CascadeCache { front: Some((layer, *wanted)), ..Default::default() };
            return Some(ShadowJob::whole(layer, *wanted));
        };
        let (x, y) = front.lag_steps(wanted);
        // Stale where the camera is going: a successor drawn for there serves this frame too
        // (it covers it), and must not be redrawn until the camera gets there.
        let stale = !front.fresh_for(lead);
        let scroll = (x, y) != (0, 0) && (!stale || !self.scrolled_last || x.abs().max(y.abs()) > 1);
        self.scrolled_last = scroll;
        if scroll {
            let job = front.scroll(layer, wanted);
            self.front = Some((layer, job.key));
            return Some(job);
        }
        if !stale {
            self.pending = None;
            return None;
        }
        let back = 1 - layer;
        let (target, band, edges) = match self.pending.take() {
            // Finish a refresh while its map would still do, so a camera that keeps moving
            // still gets new maps; in the bands it was begun with.
            Some((pending, band, edges)) if pending.covers(wanted) => (pending, band, edges),
            _ => {
                let target = if lead.covers(wanted) { *lead } else { *wanted };
                let edges = plan(&target, bands);
                debug_assert!(edges.len() as u32 == bands + 1 && edges.windows(2).all(|w| w[0] < w[1]));
                (target, 0, edges)
            }
        };
        let job = ShadowJob::band_of(back, target, band, &edges);
        if band as usize + 2 == edges.len() {
            self.front = Some((back, target));
        } else {
            self.pending = Some((target, band + 1, edges));
        }
        Some(job)
    }
}

#[cfg(test)]
#[path = "shadow_cache_tests.rs"]
mod tests;
