//! Scattering trees over the terrain: deterministic, tile by tile.
//!
//! The world is cut into square tiles of `TILE_M` aligned to the world origin. Each tile of
//! each layer has its own random stream, seeded by a hash of (layer seed, layer index, tile
//! coordinates), so a tile's trees never depend on which tiles were made before it or on the
//! camera. Within a tile, a jittered grid of cells of the layer's spacing is laid, a random
//! subset of exactly ⌊p·cells + u⌋ cells is chosen (p = density × cell area, u uniform), and
//! each chosen cell's tree is kept where the slope, altitude and density mask allow. Choosing
//! a fixed count rather than flipping a coin per cell keeps the density over any square
//! kilometre within a percent or two of the requested one.

use crate::scene::Tree;
use crate::terrain::{normal_of, slope_deg_of, Heightmap};
use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::path::Path;

/// Side of a scatter tile, metres.
pub const TILE_M: f64 = 256.0;
/// The density cap, trees per hectare: one tree per square metre.
pub const MAX_DENSITY_PER_HA: f64 = 10_000.0;

/// A density mask over the terrain's rectangle: values in [0, 1].
#[derive(Debug, Clone)]
pub struct DensityMask {
    width: usize,
    height: usize,
    /// Row-major, north row first, as in the image.
    values: Vec<f32>,
}

impl DensityMask {
    /// Loads a greyscale PNG (8 or 16 bit); white is 1.
    pub fn load(path: &Path) -> Result<Self, String> {
        let img = image::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let (w, h) = (img.width(), img.height());
        if w > crate::terrain::MAX_HEIGHTMAP_SIDE || h > crate::terrain::MAX_HEIGHTMAP_SIDE {
            return Err(format!("{}: {w}×{h} is too large", path.display()));
        }
        let luma = img.to_luma16();
        Ok(DensityMask { width: w as usize, height: h as usize, values: luma.as_raw().iter().map(|&v| f32::from(v) / 65535.0).collect() })
    }

    /// A mask of `width` × `height` values in [0, 1], rows north first.
    pub fn from_values(width: usize, height: usize, values: Vec<f32>) -> Self {
        assert_eq!(values.len(), width * height, "a mask needs a value per texel");
        DensityMask { width, height, values }
    }

    /// The mask's value at fractions (u east, v north) of the terrain rectangle (nearest).
    pub fn at(&self, u: f64, v: f64) -> f64 {
        let x = ((u * self.width as f64) as usize).min(self.width - 1);
        let y = (((1.0 - v) * self.height as f64) as usize).min(self.height - 1);
        f64::from(self.values[y * self.width + x])
    }
}

/// One layer of the forest, ready to scatter.
#[derive(Debug, Clone)]
pub struct ScatterLayer {
    /// Index of the species in the scene.
    pub species: usize,
    /// Trees per square metre on allowed ground (≤ 1).
    pub density_per_m2: f64,
    /// Allowed slope, degrees.
    pub slope_deg: (f64, f64),
    /// Allowed altitude, metres.
    pub altitude_m: (f64, f64),
    /// Optional density mask.
    pub mask: Option<DensityMask>,
    /// Mean tree height, metres.
    pub height_m: f64,
    /// Heights vary by ± this fraction.
    pub height_variation: f64,
    /// The layer's seed.
    pub seed: u64,
}

/// A 64-bit mix of the inputs (SplitMix64's finaliser applied in turn): tile seeds that
/// differ in any input are unrelated.
fn mix(values: &[u64]) -> u64 {
    values.iter().fold(0x9e37_79b9_7f4a_7c15u64, |h, &v| {
        let mut z = (h ^ v).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    })
}

/// The tile holding a world position.
pub fn tile_of(world: DVec2) -> (i64, i64) {
    ((world.x / TILE_M).floor() as i64, (world.y / TILE_M).floor() as i64)
}

/// The trees of `layer` (the `index`-th of the forest) in tile `tile`.
pub fn tile_trees(layer: &ScatterLayer, index: usize, hm: &Heightmap, tile: (i64, i64)) -> Vec<Tree> {
    if layer.density_per_m2 <= 0.0 {
        return Vec::new();
    }
    let spacing = 1.0 / layer.density_per_m2.min(1.0).sqrt();
    let n = ((TILE_M / spacing).ceil() as usize).clamp(1, TILE_M as usize);
    let cell = TILE_M / n as f64;
    let p = (layer.density_per_m2 * cell * cell).min(1.0);
    let mut rng = Pcg64Mcg::seed_from_u64(mix(&[layer.seed, index as u64, tile.0 as u64, tile.1 as u64]));
    let cells = n * n;
    let count = ((p * cells as f64 + rng.random::<f64>()).floor() as usize).min(cells);
    // The first `count` cells of a random permutation (partial Fisher–Yates).
    let mut order: Vec<u32> = (0..cells as u32).collect();
    for k in 0..count {
        let pick = rng.random_range(k..cells);
        order.swap(k, pick);
    }
    let corner = DVec2::new(tile.0 as f64, tile.1 as f64) * TILE_M;
    let size = hm.size();
    let mut out = Vec::new();
    for &c in &order[..count] {
        let (i, j) = ((c as usize % n) as f64, (c as usize / n) as f64);
        // Jitter within the middle 80% of the cell keeps neighbours apart.
        let (jx, jy, yaw, grow, keep): (f64, f64, f64, f64, f64) = (rng.random(), rng.random(), rng.random(), rng.random(), rng.random());
        let xy = corner + DVec2::new((i + 0.1 + 0.8 * jx) * cell, (j + 0.1 + 0.8 * jy) * cell);
        if !hm.contains(xy) {
            continue;
        }
        let z = hm.height_at(xy);
        // `Heightmap::slope_deg_at` and `normal_at` from one gradient.
        let gradient = hm.gradient_at(xy);
        let slope = slope_deg_of(gradient);
        if !(layer.altitude_m.0..=layer.altitude_m.1).contains(&z) || !(layer.slope_deg.0..=layer.slope_deg.1).contains(&slope) || hm.water_at(xy) {
            continue;
        }
        if let Some(mask) = &layer.mask {
            let uv = (xy - hm.origin) / size;
            if keep >= mask.at(uv.x, uv.y) {
                continue;
            }
        }
        out.push(Tree {
            species: layer.species,
            base: DVec3::new(xy.x, xy.y, z),
            height: layer.height_m * (1.0 + layer.height_variation * (2.0 * grow - 1.0)),
            yaw_deg: yaw * 360.0,
            spacing_m: spacing,
            ground_normal: normal_of(gradient),
        });
    }
    out
}

/// Every layer's trees with bases inside [lo, hi], tile by tile.
pub fn trees_in_region(layers: &[ScatterLayer], hm: &Heightmap, lo: DVec2, hi: DVec2) -> Vec<Tree> {
    let (t0, t1) = (tile_of(lo), tile_of(hi));
    let mut out = Vec::new();
    for (index, layer) in layers.iter().enumerate() {
        for ty in t0.1..=t1.1 {
            for tx in t0.0..=t1.0 {
                out.extend(
                    tile_trees(layer, index, hm, (tx, ty))
                        .into_iter()
                        .filter(|t| t.base.x >= lo.x && t.base.y >= lo.y && t.base.x <= hi.x && t.base.y <= hi.y),
                );
            }
        }
    }
    out
}

/// Expected number of trees in a region, before slope, altitude and mask limits (an upper
/// bound used to refuse exports that would not fit in memory).
pub fn expected_count(layers: &[ScatterLayer], lo: DVec2, hi: DVec2) -> f64 {
    let area = ((hi.x - lo.x).max(0.0)) * ((hi.y - lo.y).max(0.0));
    layers.iter().map(|l| l.density_per_m2 * area).sum()
}

#[cfg(test)]
impl ScatterLayer {
    /// A test layer of species `species`: `per_ha` trees/ha of 20 m ± 20 % on any slope and
    /// altitude.
    pub(crate) fn uniform_for_tests(species: usize, per_ha: f64, seed: u64) -> Self {
        ScatterLayer {
            species,
            density_per_m2: per_ha / 10_000.0,
            slope_deg: (0.0, 90.0),
            altitude_m: (-1e4, 1e4),
            mask: None,
            height_m: 20.0,
            height_variation: 0.2,
            seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(size: f64) -> Heightmap {
        Heightmap::from_rows_north_first(2, 2, &[100.0; 4], DVec2::ZERO, DVec2::splat(size))
    }

    fn layer(per_ha: f64) -> ScatterLayer {
        ScatterLayer::uniform_for_tests(0, per_ha, 7)
    }

    #[test]
    fn density_over_a_square_kilometre_is_within_5_percent() {
        let hm = flat(5_000.0);
        for per_ha in [0.5, 3.0, 47.0, 300.0, 2_500.0] {
            // A square kilometre not aligned to tiles.
            let lo = DVec2::new(1_130.0, 2_070.0);
            let trees = trees_in_region(&[layer(per_ha)], &hm, lo, lo + DVec2::splat(1_000.0));
            let want = per_ha * 100.0;
            let got = trees.len() as f64;
            assert!((got - want).abs() <= 0.05 * want.max(20.0), "{per_ha}/ha: {got} trees, want {want}");
        }
    }

    #[test]
    fn the_same_trees_in_any_tile_order() {
        let hm = flat(3_000.0);
        let layers = [layer(200.0)];
        let whole = trees_in_region(&layers, &hm, DVec2::ZERO, DVec2::splat(1_024.0));
        let mut pieces = Vec::new();
        for (tx, ty) in [(3, 1), (0, 0), (2, 3), (1, 2), (3, 3), (0, 3), (2, 0), (1, 1), (3, 0), (0, 1), (2, 2), (1, 0), (3, 2), (0, 2), (2, 1), (1, 3)] {
            pieces.extend(tile_trees(&layers[0], 0, &hm, (tx, ty)));
        }
        let key = |t: &Tree| (t.base.x.to_bits(), t.base.y.to_bits());
        let (mut a, mut b): (Vec<_>, Vec<_>) = (whole.iter().map(key).collect(), pieces.iter().map(key).collect());
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn slope_and_altitude_limits_hold_for_every_tree() {
        // A valley: heights rise away from x = 1000, slopes grow with distance.
        let rows: Vec<f32> = (0..41).flat_map(|_| (0..41).map(|i| (0.002 * ((i as f32 - 20.0) * 50.0).powi(2)) + 100.0)).collect();
        let hm = Heightmap::from_rows_north_first(41, 41, &rows, DVec2::ZERO, DVec2::splat(2_000.0));
        let l = ScatterLayer { slope_deg: (5.0, 30.0), altitude_m: (120.0, 1_500.0), ..layer(500.0) };
        let trees = trees_in_region(std::slice::from_ref(&l), &hm, DVec2::ZERO, DVec2::splat(2_000.0));
        assert!(trees.len() > 1000, "{} trees", trees.len());
        for t in &trees {
            let xy = t.base.truncate();
            assert!((5.0..=30.0).contains(&hm.slope_deg_at(xy)), "{t:?}");
            assert!((120.0..=1_500.0).contains(&t.base.z) && (t.base.z - hm.height_at(xy)).abs() < 1e-9);
            assert!((16.0..=24.0).contains(&t.height) && (0.0..360.0).contains(&t.yaw_deg));
        }
    }

    #[test]
    fn zero_density_and_a_black_mask_place_nothing_and_the_cap_is_one_per_square_metre() {
        let hm = flat(1_000.0);
        assert!(trees_in_region(&[layer(0.0)], &hm, DVec2::ZERO, DVec2::splat(1_000.0)).is_empty());
        let black = DensityMask { width: 1, height: 1, values: vec![0.0] };
        assert!(trees_in_region(&[ScatterLayer { mask: Some(black), ..layer(100.0) }], &hm, DVec2::ZERO, DVec2::splat(1_000.0)).is_empty());
        let capped = tile_trees(&layer(MAX_DENSITY_PER_HA), 0, &hm, (1, 1));
        assert_eq!(capped.len(), (TILE_M * TILE_M) as usize);
    }

    #[test]
    fn near_vertical_slopes_and_one_cell_terrain_stay_finite() {
        let hm = Heightmap::from_rows_north_first(2, 2, &[0.0, 1.0e5, 0.0, 1.0e5], DVec2::ZERO, DVec2::splat(100.0));
        let l = ScatterLayer { slope_deg: (0.0, 90.0), ..layer(1_000.0) };
        for t in trees_in_region(std::slice::from_ref(&l), &hm, DVec2::ZERO, DVec2::splat(100.0)) {
            assert!(t.base.is_finite() && t.height.is_finite());
        }
        assert!(hm.slope_deg_at(DVec2::splat(50.0)) > 89.9);
    }

    #[test]
    fn water_holds_no_tree_and_the_land_keeps_its_density() {
        // A coast: heights fall from 40 m in the east to −40 m in the west; water up to 0 m, so
        // the shore runs north-south through the middle.
        let rows: Vec<f32> = (0..21).flat_map(|_| (0..21).map(|i| (i as f32 - 10.0) * 4.0)).collect();
        let mut hm = Heightmap::from_rows_north_first(21, 21, &rows, DVec2::ZERO, DVec2::splat(2_000.0));
        hm.flood(0.0);
        let l = ScatterLayer { altitude_m: (-1e4, 1e4), ..layer(300.0) };
        let trees = trees_in_region(std::slice::from_ref(&l), &hm, DVec2::ZERO, DVec2::splat(2_000.0));
        assert!(trees.iter().all(|t| !hm.water_at(t.base.truncate()) && t.base.x > 1_050.0), "a tree in the water");
        // The shore lies halfway between the last water sample (x = 1,000 m, 0 m high) and the
        // first dry one: the 190 ha east of x = 1,050 m hold their 300 trees/ha.
        let want = 300.0 * 190.0;
        assert!((trees.len() as f64 - want).abs() < 0.05 * want, "{} trees on 190 ha of land", trees.len());
    }
}
