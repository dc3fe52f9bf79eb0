//! Cached shadow cascades: a cascade's map is drawn for a sun direction and an anchor snapped
//! to whole steps, and kept while the sun moves less than a shadow would show and the camera
//! stays within the step. A new map is drawn into the cascade's second layer one band a
//! frame while the old one still serves, then the two swap: no frame pays for a whole map
//! unless the old one cannot serve at all (the first frame, a jump, a reload).
//!
//! Terrain and trees are static, so a map drawn for a key is exact for as long as it is kept:
//! what changes between refreshes is only which map is sampled, never what it holds.

use super::shadow::SHADOW_SIZE;
use crate::lightfield::views::view_basis;
use glam::{DMat4, DVec3};
use std::ops::Range;

/// Anchor steps per side of a map: it moves when the camera crosses one.
const STEPS_PER_SIDE: f64 = 16.0;
/// The tallest caster the sun's tolerance is sized for, metres: its shadow moves less than
/// half a texel between refreshes.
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
}

impl CascadeKey {
    /// The key a map centred on world point `camera` wants, with the sun towards `sun`.
    pub fn wanted(camera: DVec3, sun: DVec3, extent_m: f64, depth_m: f64) -> Self {
        let sun = DVec3::new(sun.x, sun.y, sun.z.max(1e-3)).normalize();
        let mut key = CascadeKey { anchor: DVec3::ZERO, sun, extent_m, depth_m, seen_from: camera };
        key.anchor = key.anchor_for(camera);
        key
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
        0.5 * self.texel_m() * sin_e * sin_e / TALLEST_CASTER_M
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
        CascadeKey::wanted(self.seen_from + lead, self.sun, self.extent_m, self.depth_m)
    }

    /// The bands (at most `most`) to spread a refresh over for a camera moving `per_frame`
    /// metres a frame: few enough that the camera moves no more than `ahead` can lead it by
    /// while the refresh is drawn, so that refreshes keep up with it.
    pub fn refresh_bands(&self, per_frame: DVec3, most: u32) -> u32 {
        let frames = LEAD_STEPS * self.step_m() / per_frame.length().max(1e-9);
        (frames.floor().min(f64::from(most)) as u32).max(1)
    }

    /// Whether a map drawn for `self` is the one a frame wanting `wanted` would draw. The
    /// camera is snapped in this map's own frame: a sun that turns within the tolerance must
    /// not move the anchor by rounding.
    pub fn serves(&self, wanted: &CascadeKey) -> bool {
        self.same_frame(wanted) && self.anchor_for(wanted.seen_from) == self.anchor && self.sun.angle_between(wanted.sun) <= self.sun_tolerance()
    }

    /// Whether a map drawn for `self` may still be sampled by a frame wanting `wanted` while
    /// its successor is drawn: a step or two behind the camera and a little behind the sun.
    pub fn covers(&self, wanted: &CascadeKey) -> bool {
        // Across the sun the map's coverage lags, per axis of its square as `held_half_side`
        // allows for; along it only the depth range's margin does, which holds a step of it.
        let lag = self.anchor_for(wanted.seen_from) - self.anchor;
        let basis = view_basis(self.sun);
        let across = lag.dot(basis.right).abs().max(lag.dot(basis.up).abs()) / self.step_m();
        let along = lag.dot(basis.back).abs() / self.depth_step_m();
        self.same_frame(wanted) && across <= LAG_STEPS + 1e-9 && along <= 1.0 + 1e-9 && self.sun.angle_between(wanted.sun) <= LAG_TOLERANCES * self.sun_tolerance()
    }
}

/// This frame's drawing for one cascade: `bands` of the `of` horizontal bands of `layer`,
/// for `key`. All bands at once when the cascade had nothing it could sample.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowJob {
    /// Array layer drawn into.
    pub layer: u32,
    /// What the map is drawn for.
    pub key: CascadeKey,
    /// The bands drawn this frame; band 0 clears the layer.
    pub bands: Range<u32>,
    /// Bands in the whole map.
    pub of: u32,
}

impl ShadowJob {
    /// The scissor rectangle of this frame's bands (x, y, width, height), texels.
    pub fn scissor(&self) -> [u32; 4] {
        let row = |b: u32| b * SHADOW_SIZE / self.of;
        [0, row(self.bands.start), SHADOW_SIZE, row(self.bands.end) - row(self.bands.start)]
    }

    /// The bands' extent in the map's clip-space y, (low, high): band 0 is the top (y = 1).
    pub fn clip_y(&self) -> (f64, f64) {
        let y = |b: u32| 1.0 - 2.0 * f64::from(b) / f64::from(self.of);
        (y(self.bands.end), y(self.bands.start))
    }
}

/// One cascade's two layers: the map sampled, and the one being drawn.
#[derive(Debug, Clone, Default)]
pub struct CascadeCache {
    /// Which layer of the pair is sampled, and what it holds.
    front: Option<(u32, CascadeKey)>,
    /// The successor being drawn into the other layer, its next band and its bands in all.
    pending: Option<(CascadeKey, u32, u32)>,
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

    /// Decides this frame's drawing for a frame wanting `wanted`, with refreshes spread over
    /// `bands` frames; the returned layer is of the pair (0 or 1). After it, [`front`] is the
    /// map to sample this frame (a refresh's last band swaps it in at once). `lead` is the
    /// key wanted where the camera will be when a refresh begun now ends (`CascadeKey::ahead`;
    /// `wanted` itself for a camera at rest): a successor is begun as soon as the map would
    /// not serve there, and drawn for there, so that a moving camera finds it ready instead of
    /// outrunning the old map.
    pub fn advance(&mut self, wanted: &CascadeKey, lead: &CascadeKey, bands: u32) -> Option<ShadowJob> {
        let bands = bands.max(1);
        match self.front {
            Some((_, key)) if key.serves(wanted) && key.serves(lead) => {
                self.pending = None;
                None
            }
            Some((layer, key)) if key.covers(wanted) => {
                let back = 1 - layer;
                let (target, band, of) = match self.pending.take() {
                    // Finish a refresh while its map would still do, so a camera that keeps
                    // moving still gets new maps; in the bands it was begun with.
                    Some((pending, band, of)) if pending.covers(wanted) => (pending, band, of),
                    _ if lead.covers(wanted) => (*lead, 0, bands),
                    _ => (*wanted, 0, bands),
                };
                if band + 1 == of {
                    self.front = Some((back, target));
                } else {
                    self.pending = Some((target, band + 1, of));
                }
                Some(ShadowJob { layer: back, key: target, bands: band..band + 1, of })
            }
            _ => {
                let layer = self.front.map_or(0, |(l, _)| 1 - l);
                self.front = Some((layer, *wanted));
                self.pending = None;
                Some(ShadowJob { layer, key: *wanted, bands: 0..bands, of: bands })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sun(elevation_deg: f64, azimuth_deg: f64) -> DVec3 {
        crate::sun::SunPosition { azimuth_deg, elevation_deg }.direction()
    }

    #[test]
    fn a_camera_that_stays_draws_its_map_once() {
        let mut c = CascadeCache::default();
        let key = CascadeKey::wanted(DVec3::new(1.0e4, 2.0e4, 900.0), sun(40.0, 200.0), 2400.0, 4400.0);
        let first = c.advance(&key, &key, 8).unwrap();
        assert_eq!(first.bands, 0..8, "nothing to sample yet: the whole map at once");
        for _ in 0..100 {
            assert!(c.advance(&key, &key, 8).is_none());
        }
        assert_eq!(c.front(), Some((first.layer, key)));
    }

    #[test]
    fn crossing_a_step_draws_the_next_map_a_band_a_frame_then_swaps() {
        let mut c = CascadeCache::default();
        let s = sun(40.0, 200.0);
        let at = |x: f64| CascadeKey::wanted(DVec3::new(x, 0.0, 900.0), s, 2400.0, 4400.0);
        let old = c.advance(&at(0.0), &at(0.0), 8).unwrap();
        // 150 m steps: 10 m does not move the map, 250 m does.
        assert!(c.advance(&at(10.0), &at(10.0), 8).is_none());
        let moved = at(250.0);
        assert_ne!(moved.anchor, at(0.0).anchor);
        for band in 0..8 {
            let job = c.advance(&moved, &moved, 8).unwrap();
            assert_eq!((job.layer, job.bands.clone()), (1 - old.layer, band..band + 1));
            let expect = if band < 7 { old.layer } else { 1 - old.layer };
            assert_eq!(c.front().unwrap().0, expect, "band {band}");
        }
        assert_eq!(c.front(), Some((1 - old.layer, moved)));
        assert!(c.advance(&moved, &moved, 8).is_none());
    }

    #[test]
    fn a_camera_moving_fast_finds_each_successor_ready_and_never_redraws_at_once() {
        // 600 m maps (37.5 m steps) refreshed over 8 frames, with the camera flying 8.8 m a
        // frame (528 m/s): 70 m a refresh, more than a map's lag allows without looking ahead.
        let s = sun(40.0, 200.0);
        let per_frame = DVec3::new(6.0, -6.4, 0.0);
        let at = |k: u32| CascadeKey::wanted(DVec3::new(0.0, 0.0, 900.0) + per_frame * f64::from(k), s, 600.0, 4400.0);
        let run = |lead: bool| {
            let mut c = CascadeCache::default();
            let mut whole = 0;
            for k in 0..400 {
                let wanted = at(k);
                // 56.25 m of lead at most: 6 bands of 8.8 m.
                let bands = if lead { wanted.refresh_bands(per_frame, 8) } else { 8 };
                assert_eq!(bands, if lead { 6 } else { 8 });
                let ahead = if lead { wanted.ahead(per_frame, bands) } else { wanted };
                if let Some(job) = c.advance(&wanted, &ahead, bands) {
                    whole += usize::from(job.bands.len() > 1);
                }
                let (_, front) = c.front().unwrap();
                assert!(front.covers(&wanted), "frame {k}: the map sampled covers the frame");
            }
            whole
        };
        assert!(run(false) > 10, "without the lead the camera outruns its maps");
        assert_eq!(run(true), 1, "with it only the first frame draws a whole map");
        // The lead stops where a map still covers the frame.
        let far = at(0).ahead(per_frame * 100.0, 8);
        assert!(far.covers(&at(0)) && (far.seen_from - at(0).seen_from).length() <= 1.5 * 37.5 + 1e-9);
        assert_eq!(at(0).ahead(DVec3::ZERO, 8), at(0));
        assert_eq!(at(0).refresh_bands(DVec3::ZERO, 8), 8, "a camera at rest: the most bands");
        assert_eq!(at(0).refresh_bands(per_frame * 100.0, 8), 1);
    }

    #[test]
    fn a_jump_or_a_new_sun_redraws_at_once_and_small_sun_moves_wait() {
        let mut c = CascadeCache::default();
        let key = |e: f64, x: f64| CascadeKey::wanted(DVec3::new(x, 0.0, 900.0), sun(e, 200.0), 300.0, 4400.0);
        c.advance(&key(40.0, 0.0), &key(40.0, 0.0), 4);
        assert!(c.advance(&key(40.0001, 0.0), &key(40.0001, 0.0), 4).is_none(), "a ten-thousandth of a degree moves no shadow");
        assert_eq!(c.advance(&key(40.0, 5_000.0), &key(40.0, 5_000.0), 4).unwrap().bands, 0..4, "far from the old map");
        assert_eq!(c.advance(&key(45.0, 5_000.0), &key(45.0, 5_000.0), 4).unwrap().bands, 0..4, "the sun jumped");
        // A small turn past the tolerance is a refresh in bands.
        let tol = key(45.0, 5_000.0).sun_tolerance().to_degrees();
        assert_eq!(c.advance(&key(45.0 + 1.5 * tol, 5_000.0), &key(45.0 + 1.5 * tol, 5_000.0), 4).unwrap().bands, 0..1);
    }

    #[test]
    fn the_map_is_centred_near_the_camera_and_points_at_the_sun() {
        let camera = DVec3::new(1.0e5, 2.0e5, 900.0);
        let l = sun(40.0, 200.0);
        let key = CascadeKey::wanted(camera, l, 2000.0, 5000.0);
        let m = key.view_proj(camera);
        let centre = m.project_point3(DVec3::ZERO);
        // Within half a step (62.5 m of a 2000 m map) of the centre, and mid-depth within a
        // quarter of the depth step.
        assert!(centre.x.abs() <= 0.0625 + 1e-9 && centre.y.abs() <= 0.0625 + 1e-9, "{centre}");
        assert!((centre.z - 0.5).abs() <= 0.125 * 0.5 + 1e-9, "{centre}");
        assert!(m.project_point3(l * 100.0).z < centre.z, "towards the sun is nearer it");
        assert!(CascadeKey::wanted(DVec3::ZERO, sun(0.0, 90.0), 1000.0, 3000.0).view_proj(DVec3::ZERO).is_finite());
    }

    #[test]
    fn the_same_world_point_lands_on_the_same_texel_from_anywhere_in_the_step() {
        let l = sun(35.0, 120.0);
        let a = DVec3::new(10.0, 20.0, 900.0);
        let b = DVec3::new(41.3, 7.9, 905.0);
        let key = CascadeKey::wanted(a, l, 2048.0, 5000.0);
        assert!(key.serves(&CascadeKey::wanted(b, l, 2048.0, 5000.0)));
        let p = DVec3::new(150.0, -80.0, 300.0);
        let (pa, pb) = (key.view_proj(a).project_point3(p - a), key.view_proj(b).project_point3(p - b));
        assert!((pa - pb).length() < 1e-9, "{pa} {pb}");
    }

    #[test]
    fn the_footprint_lies_where_the_sun_casts_the_map_on_the_ground() {
        // The sun in the west, 45° up: the map around a camera 500 m up falls 500 m east of
        // it on flat ground at 0, stretched √2 east-west.
        let key = CascadeKey::wanted(DVec3::new(0.0, 0.0, 500.0), sun(45.0, 270.0), 300.0, 4000.0);
        let (lo, hi) = key.ground_box(0.0, 0.0);
        let centre = (lo + hi) * 0.5;
        assert!((centre.x - 500.0).abs() < 25.0 && centre.y.abs() < 25.0 && centre.z == 0.0, "{centre}");
        let size = hi - lo;
        assert!((size.x - 300.0 * 2f64.sqrt()).abs() < 1.0 && (size.y - 300.0).abs() < 1.0, "{size}");
    }

    #[test]
    fn bands_tile_the_map_top_down() {
        let key = CascadeKey::wanted(DVec3::ZERO, sun(30.0, 0.0), 300.0, 1000.0);
        let job = |b: u32| ShadowJob { layer: 0, key, bands: b..b + 1, of: 8 };
        assert_eq!(job(0).scissor(), [0, 0, SHADOW_SIZE, SHADOW_SIZE / 8]);
        assert_eq!(job(7).scissor()[1] + job(7).scissor()[3], SHADOW_SIZE);
        assert_eq!(job(0).clip_y(), (0.75, 1.0));
        assert_eq!(job(7).clip_y(), (-1.0, -0.75));
    }
}
