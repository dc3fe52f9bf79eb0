//! What a frame draws into one cascade's map: a rectangle of the map's window (a band of a new
//! map, or the strip a scrolled map gained), and where that rectangle lies on the map's
//! toroidal texture.
//!
//! A map's texels are fixed to the world: texel (c, r) of the texture holds the world points
//! whose sun-frame coordinates are c and r texels modulo the map's size. A window (the square
//! the map holds, around its anchor) therefore starts at some texel offset and wraps around
//! the texture's edges, which the shadow sampler repeats across. Moving the window by whole
//! steps leaves every texel it keeps where it was: only the new strip is drawn.

use super::shadow::SHADOW_SIZE;
use super::shadow_cache::CascadeKey;
use glam::{DMat4, DVec3};

/// This frame's drawing for one cascade: window texels `rect` of layer `layer`, for `key`.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowJob {
    /// Array layer drawn into (of the cascade's pair).
    pub layer: u32,
    /// What the map holds once drawn.
    pub key: CascadeKey,
    /// Window texels drawn: x, y, width, height, row 0 at the top (the map's `up` edge).
    pub rect: [u32; 4],
    /// Whether the pass clears the whole layer first (the first band of a new map); otherwise
    /// it clears `rect` only, which held other ground before.
    pub clears_layer: bool,
}

/// Part of a job's rectangle that does not cross the texture's edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Piece {
    /// Texture texels: x, y, width, height.
    pub scissor: [u32; 4],
    /// The same texels in the window: x, y, width, height (row 0 at the top).
    pub window: [u32; 4],
    /// Whether the piece's window texels wrapped past the texture's right (x) and bottom (y)
    /// edges to land where it is.
    pub wrapped: (bool, bool),
}

impl ShadowJob {
    /// All of a new map for `key` at once.
    pub fn whole(layer: u32, key: CascadeKey) -> Self {
        ShadowJob { layer, key, rect: [0, 0, SHADOW_SIZE, SHADOW_SIZE], clears_layer: true }
    }

    /// Band `band` of the `of` equal horizontal bands of a new map for `key`, top down; band 0
    /// clears the layer.
    #[cfg(test)]
    pub fn band(layer: u32, key: CascadeKey, band: u32, of: u32) -> Self {
        Self::band_of(layer, key, band, &even_edges(of))
    }

    /// Band `band` of a new map for `key` whose bands lie between window rows `edges` (top
    /// down, from 0 to `SHADOW_SIZE`); band 0 clears the layer.
    pub fn band_of(layer: u32, key: CascadeKey, band: u32, edges: &[u32]) -> Self {
        let (top, bottom) = (edges[band as usize], edges[band as usize + 1]);
        ShadowJob { layer, key, rect: [0, top, SHADOW_SIZE, bottom - top], clears_layer: band == 0 }
    }

    /// The job's rectangle in the window's clip space: (x low, x high, y low, y high).
    pub fn clip_rect(&self) -> (f64, f64, f64, f64) {
        window_clip_rect(self.rect)
    }

    /// `view_proj` (the window's) stretched so that the job's rectangle fills clip space: the
    /// volume whose contents the job draws.
    pub fn volume(&self, view_proj: DMat4) -> DMat4 {
        let (x0, x1, y0, y1) = self.clip_rect();
        DMat4::from_translation(DVec3::new(-(x0 + x1) / (x1 - x0), -(y0 + y1) / (y1 - y0), 0.0))
            * DMat4::from_scale(DVec3::new(2.0 / (x1 - x0), 2.0 / (y1 - y0), 1.0))
            * view_proj
    }

    /// The rectangle on the texture, split where it crosses the texture's edges: one to four
    /// pieces.
    pub fn pieces(&self) -> Vec<Piece> {
        let (ox, oy) = self.key.texel_offset();
        let [x, y, w, h] = self.rect;
        let mut pieces = Vec::new();
        // A texture texel t of a piece lies at window texel t − offset, plus a whole map where
        // the piece wrapped.
        let window = |t: u32, offset: u32, wrapped: bool| t + if wrapped { SHADOW_SIZE } else { 0 } - offset;
        for (x0, x1, wx) in split(x, x + w, ox) {
            for (y0, y1, wy) in split(y, y + h, oy) {
                let (wx0, wy0) = (window(x0, ox, wx), window(y0, oy, wy));
                pieces.push(Piece { scissor: [x0, y0, x1 - x0, y1 - y0], window: [wx0, wy0, x1 - x0, y1 - y0], wrapped: (wx, wy) });
            }
        }
        pieces
    }
}

/// Window texels `[x, y, w, h]` (row 0 at the top) in the window's clip space: (x low, x
/// high, y low, y high).
pub fn window_clip_rect(rect: [u32; 4]) -> (f64, f64, f64, f64) {
    let n = f64::from(SHADOW_SIZE);
    let [x, y, w, h] = rect.map(f64::from);
    (2.0 * x / n - 1.0, 2.0 * (x + w) / n - 1.0, 1.0 - 2.0 * (y + h) / n, 1.0 - 2.0 * y / n)
}

impl Piece {
    /// Camera-relative world → the texture's clip space for this piece: the key's texture
    /// matrix, less a whole map where the piece wrapped.
    pub fn view_proj(&self, key: &CascadeKey, camera: DVec3) -> DMat4 {
        let x = if self.wrapped.0 { -2.0 } else { 0.0 };
        let y = if self.wrapped.1 { 2.0 } else { 0.0 };
        DMat4::from_translation(DVec3::new(x, y, 0.0)) * key.texture_view_proj(camera)
    }
}

/// The edges of `of` equal bands of the window's rows, top down.
pub fn even_edges(of: u32) -> Vec<u32> {
    let of = of.clamp(1, SHADOW_SIZE);
    (0..=of).map(|b| b * SHADOW_SIZE / of).collect()
}

/// The edges (window rows, top down, from 0 to `SHADOW_SIZE`) of `of` bands that share
/// `row_cost` (a cost for each of the window's `SHADOW_SIZE` rows) out about evenly, each at
/// least one row high: a refresh spread over `of` frames then costs each of them about the
/// same, wherever in the window its trees stand. Equal bands where nothing costs.
pub fn balanced_edges(row_cost: &[f64], of: u32) -> Vec<u32> {
    debug_assert_eq!(row_cost.len(), SHADOW_SIZE as usize);
    let of = of.clamp(1, SHADOW_SIZE);
    let total: f64 = row_cost.iter().map(|c| c.max(0.0)).sum();
    if !(total > 0.0 && total.is_finite()) {
        return even_edges(of);
    }
    let mut edges = vec![0];
    let mut sum = 0.0;
    for (row, cost) in row_cost.iter().enumerate() {
        sum += cost.max(0.0);
        let bands_left = of - (edges.len() as u32 - 1);
        let rows_left = SHADOW_SIZE - (row as u32 + 1);
        // Close band b after this row once the rows so far hold b / of of the cost, or when
        // the rows left are just enough for one each of the bands still to come.
        let due = sum >= total * f64::from(edges.len() as u32) / f64::from(of);
        if bands_left > 1 && (due || rows_left == bands_left - 1) {
            edges.push(row as u32 + 1);
        }
    }
    edges.push(SHADOW_SIZE);
    edges
}

/// What drawing each row of `key`'s window costs, for [`balanced_edges`]: the trees standing
/// in it (by the middle of their height, seen from `camera`), and the ground, which every row
/// holds, as much in all as the trees (measured on the demo: a band of the far map with no
/// tree in it cost 1.1 ms, the dearest 5.9 ms, with the sixteen bands' trees about as dear as
/// their ground in all).
pub fn row_costs<'t>(key: &CascadeKey, camera: DVec3, trees: impl Iterator<Item = &'t crate::scene::Tree>) -> Vec<f64> {
    let n = SHADOW_SIZE as usize;
    let mut cost = vec![0.0; n];
    let view_proj = key.view_proj(camera);
    let mut counted = 0.0_f64;
    for t in trees {
        let p = view_proj.project_point3(t.base + DVec3::Z * (0.5 * t.height) - camera);
        if p.x.abs() <= 1.0 && p.y.abs() <= 1.0 {
            // Clip y 1 is row 0, the window's top.
            let row = ((1.0 - p.y) * 0.5 * n as f64) as usize;
            cost[row.min(n - 1)] += 1.0;
            counted += 1.0;
        }
    }
    let ground = counted.max(1.0) / n as f64;
    cost.iter_mut().for_each(|c| *c += ground);
    cost
}

/// Window texels `lo..hi` shifted by `offset` on a texture of `SHADOW_SIZE`: the texture
/// intervals they fall on, each with whether it wrapped past the edge.
fn split(lo: u32, hi: u32, offset: u32) -> Vec<(u32, u32, bool)> {
    let n = SHADOW_SIZE;
    let (lo, hi) = (lo + offset, hi + offset);
    if hi <= n {
        vec![(lo, hi, false)]
    } else if lo >= n {
        vec![(lo - n, hi - n, true)]
    } else {
        vec![(lo, n, false), (0, hi - n, true)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key_at(x: f64, y: f64) -> CascadeKey {
        let sun = crate::sun::SunPosition { azimuth_deg: 200.0, elevation_deg: 40.0 }.direction();
        CascadeKey::wanted(DVec3::new(x, y, 900.0), sun, 1024.0, 4000.0)
    }

    #[test]
    fn bands_tile_the_window_top_down() {
        let key = key_at(0.0, 0.0);
        let job = |b: u32| ShadowJob::band(0, key, b, 8);
        assert_eq!(job(0).rect, [0, 0, SHADOW_SIZE, SHADOW_SIZE / 8]);
        assert_eq!(job(7).rect[1] + job(7).rect[3], SHADOW_SIZE);
        assert!(job(0).clears_layer && !job(1).clears_layer);
        assert_eq!(job(0).clip_rect(), (-1.0, 1.0, 0.75, 1.0));
        assert_eq!(job(7).clip_rect(), (-1.0, 1.0, -1.0, -0.75));
        // The volume of a band is that band of the window, stretched to the whole clip space.
        let m = key.view_proj(DVec3::ZERO);
        let v = job(0).volume(m);
        let p = m.inverse().project_point3(DVec3::new(0.3, 0.875, 0.5));
        assert!((v.project_point3(p) - DVec3::new(0.3, 0.0, 0.5)).length() < 1e-9);
    }

    #[test]
    fn balanced_bands_share_the_cost_and_tile_the_window() {
        let n = SHADOW_SIZE as usize;
        let check = |edges: &[u32], of: usize| {
            assert_eq!(edges.len(), of + 1);
            assert_eq!((edges[0], edges[of]), (0, SHADOW_SIZE));
            assert!(edges.windows(2).all(|w| w[0] < w[1]), "{edges:?}");
        };
        // Nothing costs, or every row the same: equal bands.
        assert_eq!(balanced_edges(&vec![0.0; n], 8), even_edges(8));
        assert_eq!(balanced_edges(&vec![1.0; n], 8), even_edges(8));
        // Trees in the middle eighth, the ground everywhere: the bands there are narrow, and
        // each band's share is within one row's cost of an even share.
        let cost: Vec<f64> = (0..n).map(|r| 1.0 + if (n * 7 / 16..n * 9 / 16).contains(&r) { 30.0 } else { 0.0 }).collect();
        let edges = balanced_edges(&cost, 8);
        check(&edges, 8);
        let total: f64 = cost.iter().sum();
        for w in edges.windows(2) {
            let share: f64 = cost[w[0] as usize..w[1] as usize].iter().sum();
            assert!((share - total / 8.0).abs() <= 31.0, "{edges:?}: {share} of {total}");
        }
        assert!(edges[4] - edges[3] < SHADOW_SIZE / 16, "{edges:?}");
        // All the cost in the last row: every band still gets a row.
        let mut last = vec![0.0; n];
        last[n - 1] = 5.0;
        let edges = balanced_edges(&last, 16);
        check(&edges, 16);
        assert_eq!(edges[15], SHADOW_SIZE - 1);
        // Bad costs fall back to equal bands.
        assert_eq!(balanced_edges(&vec![f64::NAN; n], 4), even_edges(4));
        // The bands' rectangles tile the window.
        let key = key_at(0.0, 0.0);
        let edges = balanced_edges(&cost, 8);
        let rows: u32 = (0..8).map(|b| ShadowJob::band_of(0, key, b, &edges).rect[3]).sum();
        assert_eq!(rows, SHADOW_SIZE);
    }

    #[test]
    fn pieces_cover_the_rectangle_once_on_the_texture() {
        for (x, y) in [(0.0, 0.0), (130.0, -700.0), (-5_000.0, 12_345.0)] {
            let key = key_at(x, y);
            for job in [ShadowJob::whole(0, key), ShadowJob::band(1, key, 3, 8), ShadowJob { layer: 0, key, rect: [960, 0, 64, SHADOW_SIZE], clears_layer: false }] {
                let pieces = job.pieces();
                let area: u32 = pieces.iter().map(|p| p.scissor[2] * p.scissor[3]).sum();
                assert_eq!(area, job.rect[2] * job.rect[3]);
                assert!(pieces.len() <= 4);
                for p in &pieces {
                    assert!(p.scissor[0] + p.scissor[2] <= SHADOW_SIZE && p.scissor[1] + p.scissor[3] <= SHADOW_SIZE, "{p:?}");
                }
                // In the window, the pieces tile the job's rectangle: each of its texels lies in
                // exactly one, and lands on the texture where the piece's scissor says.
                let (ox, oy) = key.texel_offset();
                for (tx, ty) in [(0, 0), (job.rect[2] - 1, job.rect[3] - 1), (job.rect[2] / 2, job.rect[3] / 3), (63, 1)] {
                    let (wx, wy) = (job.rect[0] + tx.min(job.rect[2] - 1), job.rect[1] + ty.min(job.rect[3] - 1));
                    let inside = |r: [u32; 4]| (r[0]..r[0] + r[2]).contains(&wx) && (r[1]..r[1] + r[3]).contains(&wy);
                    let holding: Vec<&Piece> = pieces.iter().filter(|p| inside(p.window)).collect();
                    assert_eq!(holding.len(), 1, "window texel ({wx}, {wy}) of {job:?}");
                    let p = holding[0];
                    let on_texture = ((wx + ox) % SHADOW_SIZE, (wy + oy) % SHADOW_SIZE);
                    assert_eq!(on_texture, (p.scissor[0] + wx - p.window[0], p.scissor[1] + wy - p.window[1]), "{p:?}");
                }
            }
        }
    }

    #[test]
    fn a_world_point_lands_on_the_same_texel_from_every_window_and_piece() {
        // Two windows three steps apart hold a point both see on one texel of the texture.
        let (a, b) = (key_at(0.0, 0.0), key_at(190.0, -130.0));
        assert_ne!(a.anchor, b.anchor);
        let camera = DVec3::new(20.0, 5.0, 900.0);
        let p = DVec3::new(40.0, -60.0, 880.0) - camera;
        let texel = |key: &CascadeKey| {
            let c = key.texture_view_proj(camera).project_point3(p);
            let n = f64::from(SHADOW_SIZE);
            (((c.x * 0.5 + 0.5) * n).rem_euclid(n), ((0.5 - c.y * 0.5) * n).rem_euclid(n))
        };
        let (ta, tb) = (texel(&a), texel(&b));
        assert!((ta.0 - tb.0).abs() < 1e-6 && (ta.1 - tb.1).abs() < 1e-6, "{ta:?} {tb:?}");
        // Drawn through whichever piece holds it, the point falls inside that piece's scissor.
        for key in [a, b] {
            let held: Vec<_> = ShadowJob::whole(0, key)
                .pieces()
                .into_iter()
                .filter(|piece| {
                    let c = piece.view_proj(&key, camera).project_point3(p);
                    let n = f64::from(SHADOW_SIZE);
                    let (x, y) = ((c.x * 0.5 + 0.5) * n, (0.5 - c.y * 0.5) * n);
                    let [sx, sy, w, h] = piece.scissor.map(f64::from);
                    (sx..sx + w).contains(&x) && (sy..sy + h).contains(&y)
                })
                .collect();
            assert_eq!(held.len(), 1, "{key:?}");
        }
    }
}
