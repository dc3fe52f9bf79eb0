//! The points of a light-field view that a distant billboard shows, read from the view's mip
//! level as the GPU's sampler reads them (`fs_card_depth`, `fs_card_light`): what
//! `crown_light` derives the canopy layer's crowns from, so that the far forest shows what
//! the billboards it replaces show.

use super::views::ViewBasis;
use glam::DVec3;
use half::f16;

/// Coverage at or over which a billboard at mip level `level` shows a texel (`alpha_cut` in
/// shaders/reconstruct.inc.wgsl).
pub(super) fn alpha_cut(level: usize) -> f32 {
    0.5 + (0.15 - 0.5) * (level as f32 / 4.0).clamp(0.0, 1.0)
}

/// One mip level of one view, decoded: coverage, premultiplied linear colour, and depth and
/// sky visibility δ over coverage per texel.
pub(super) struct Level {
    pub side: usize,
    coverage: Vec<f32>,
    color: Vec<[f32; 3]>,
    depth: Vec<f32>,
    occlusion: Vec<f32>,
}

/// A level filtered at a point: coverage, and premultiplied colour, depth and δ.
pub(super) struct Filtered {
    pub coverage: f32,
    pub color: [f32; 3],
    pub depth: f32,
    pub occlusion: f32,
}

impl Level {
    /// `color` the level's premultiplied sRGB-encoded RGBA (`textures::view_levels`), `data`
    /// its premultiplied depth and δ, `lut` sRGB to linear.
    pub fn new(side: usize, color: &[u8], data: &[u16], lut: &[f32; 256]) -> Self {
        let texels = side * side;
        let coverage: Vec<f32> = (0..texels).map(|i| f32::from(color[4 * i + 3]) / 255.0).collect();
        let color = (0..texels).map(|i| std::array::from_fn(|k| lut[color[4 * i + k] as usize])).collect();
        let straight = |k: usize| (0..texels).map(|i| f16::from_bits(data[2 * i + k]).to_f32() / coverage[i].max(1e-4)).collect();
        Level { side, color, depth: straight(0), occlusion: straight(1), coverage }
    }

    /// The level filtered bilinearly at (u, v) with clamped edges, as the GPU's sampler reads it.
    pub fn bilinear(&self, u: f64, v: f64) -> Filtered {
        let n = self.side as f64;
        let (x, y) = ((u * n - 0.5).clamp(0.0, n - 1.0), (v * n - 0.5).clamp(0.0, n - 1.0));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.side - 1), (y0 + 1).min(self.side - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let mut f = Filtered { coverage: 0.0, color: [0.0; 3], depth: 0.0, occlusion: 0.0 };
        for (xi, yi, w) in [(x0, y0, (1.0 - fx) * (1.0 - fy)), (x1, y0, fx * (1.0 - fy)), (x0, y1, (1.0 - fx) * fy), (x1, y1, fx * fy)] {
            let i = yi * self.side + xi;
            f.coverage += w * self.coverage[i];
            (0..3).for_each(|k| f.color[k] += w * self.color[i][k]);
            f.depth += w * self.coverage[i] * self.depth[i];
            f.occlusion += w * self.coverage[i] * self.occlusion[i];
        }
        f
    }
}

/// Points a side at which a level's billboards are sampled: a billboard's pixels fall
/// anywhere on its card, between texel centres too, where the filtered coverage and depth are
/// not the texels' own (a distant tree's pixels sit mostly on its blurred rim). At least 16,
/// so that the coarse levels are sampled between their texels; at most 32, for the time.
fn samples_per_side(side: usize) -> usize {
    side.clamp(16, 32)
}

/// A point a billboard shows.
pub(super) struct Shown {
    /// Where it lies in the view's sphere (unit radius): at the surface the view saw.
    pub point: DVec3,
    /// Its straight (not premultiplied) linear albedo.
    pub albedo: [f32; 3],
    /// Its straight sky visibility δ.
    pub occlusion: f32,
}

/// Calls `f` for each point of `eye` (a level of the view with `basis`) that a billboard
/// shows, its filtered coverage at or over `cut`, sampled evenly over the card.
pub(super) fn for_each_shown(eye: &Level, basis: &ViewBasis, cut: f32, mut f: impl FnMut(Shown)) {
    let n = samples_per_side(eye.side);
    for y in 0..n {
        for x in 0..n {
            let (u, v) = ((x as f64 + 0.5) / n as f64, (y as f64 + 0.5) / n as f64);
            let s = eye.bilinear(u, v);
            if s.coverage < cut || crate::lighting::luminance(s.color.map(f64::from)) <= 0.0 {
                continue;
            }
            let point = basis.right * (2.0 * u - 1.0) + basis.up * (1.0 - 2.0 * v) + basis.back * (1.0 - 2.0 * f64::from(s.depth / s.coverage));
            f(Shown { point, albedo: s.color.map(|c| c / s.coverage), occlusion: s.occlusion / s.coverage });
        }
    }
}
