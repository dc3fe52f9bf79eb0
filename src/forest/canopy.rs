//! The far forest's coverage map: every tree the scatter places on the terrain, box-filtered
//! into a grid over the heightmap's rectangle. Beyond the impostors, the terrain's canopy
//! layer draws the forest from it, so the far field holds trees exactly where the near field
//! does (density, masks, slope and altitude limits all act through the scatter itself).
//!
//! A texel stores, per species channel, Σ h² / A: the squared heights of the trees whose
//! bases fall in it over the texel's ground area. Multiplied by a species' silhouette area at
//! height 1 (from its light field, see `lightfield::far_field`), that is the crowns' projected
//! area per square metre of ground, the λ·A of the gap fraction T = exp(-λ·A / cos θ).

use super::scatter::{expected_count, tile_of, tile_trees, ScatterLayer, TILE_M};
use crate::terrain::Heightmap;
use glam::DVec2;

/// Species channels of the map: species 0, 1 and 2 have their own; species 3 and later share
/// the last (drawn with their mean statistics, weighted by how many trees each places).
pub const CHANNELS: usize = 4;
/// The finest texel, metres: an eighth of a scatter tile.
pub const MIN_TEXEL_M: f64 = TILE_M / 8.0;
/// The most texels along a side.
pub const MAX_SIDE: usize = 1024;
/// Beyond this many trees on the whole terrain the map holds the scatter's expected density
/// instead of its trees (about 20 s of scattering on two cores); a warning says so.
pub const MAX_COUNTED_TREES: f64 = 40.0e6;

/// The channel species `k` is summed into.
pub fn channel_of(species: usize) -> usize {
    species.min(CHANNELS - 1)
}

/// The scattered forest's density over the terrain, texel by texel.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageMap {
    /// Texels east.
    pub width: usize,
    /// Texels north.
    pub height: usize,
    /// World position of the map's south-west corner (the heightmap's), metres.
    pub origin: DVec2,
    /// A texel's sides, metres.
    pub texel_m: DVec2,
    /// Σ h² / texel area per channel, rows south first.
    pub density: Vec<[f32; CHANNELS]>,
    /// Per species, Σ h² of all its trees (weights of the shared channel).
    pub species_weight: Vec<f64>,
    /// Per species, how many trees (expected ones, when not `counted`).
    pub species_trees: Vec<f64>,
    /// Whether the map counts the scattered trees (false: the expected density, for a
    /// terrain too large to scatter whole).
    pub counted: bool,
}

impl CoverageMap {
    /// A map of no trees (a scene without a scattered forest): one texel over the whole
    /// heightmap, since nothing varies.
    pub fn empty(hm: &Heightmap, species_count: usize) -> Self {
        Self::zeros(hm, species_count, (1, 1, hm.size().max(DVec2::splat(1e-3))))
    }

    /// A map of `grid` (texels east, north, their size) holding no trees yet.
    fn zeros(hm: &Heightmap, species_count: usize, (width, height, texel_m): (usize, usize, DVec2)) -> Self {
        CoverageMap { width, height, origin: hm.origin, texel_m, density: vec![[0.0; CHANNELS]; width * height], species_weight: vec![0.0; species_count], species_trees: vec![0.0; species_count], counted: true }
    }

    /// The coverage map of `scene`'s scattered forest (logged: on a large dense terrain it
    /// takes a few seconds).
    pub fn for_scene(scene: &crate::scene::Scene) -> Self {
        let hm = &scene.terrain.heightmap;
        if scene.forest.is_empty() {
            return CoverageMap::empty(hm, scene.species.len());
        }
        let start = std::time::Instant::now();
        let map = CoverageMap::build(&scene.forest, hm, scene.species.len());
        tracing::info!(
            "far forest: coverage map of {}×{} texels of {:.0} m over the terrain ({}) in {:.2} s",
            map.width,
            map.height,
            map.texel_m.x,
            if map.counted { "every scattered tree counted" } else { "the expected density" },
            start.elapsed().as_secs_f64()
        );
        map
    }

    /// Box-filters every tree `layers` scatter over `hm`.
    pub fn build(layers: &[ScatterLayer], hm: &Heightmap, species_count: usize) -> Self {
        Self::build_counting_at_most(layers, hm, species_count, MAX_COUNTED_TREES)
    }

    fn build_counting_at_most(layers: &[ScatterLayer], hm: &Heightmap, species_count: usize, most: f64) -> Self {
        let mut map = CoverageMap::zeros(hm, species_count, grid(hm));
        let expected = expected_count(layers, hm.origin, hm.origin + hm.size());
        if expected > most {
            tracing::warn!("the far forest's coverage map holds the expected density: the terrain would hold about {expected:.0} trees, more than the {most:.0} it counts");
            map.counted = false;
            map.fill_expected(layers, hm);
            return map;
        }
        let (t0, t1) = (tile_of(hm.origin), tile_of(hm.origin + hm.size()));
        let jobs: Vec<(usize, i64, i64)> =
            (0..layers.len()).flat_map(|l| (t0.1..=t1.1).flat_map(move |ty| (t0.0..=t1.0).map(move |tx| (l, tx, ty)))).collect();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 8);
        let per_thread = jobs.len().div_ceil(threads).max(1);
        let partials: Vec<(Vec<[f32; CHANNELS]>, Vec<(f64, f64)>)> = std::thread::scope(|scope| {
            let handles: Vec<_> = jobs
                .chunks(per_thread)
                .map(|chunk| {
                    let map = &map;
                    scope.spawn(move || {
                        let mut density = vec![[0.0f32; CHANNELS]; map.density.len()];
                        let mut weight = vec![(0.0f64, 0.0f64); map.species_weight.len()];
                        for &(l, tx, ty) in chunk {
                            for t in tile_trees(&layers[l], l, hm, (tx, ty)) {
                                let h2 = t.height * t.height;
                                density[map.texel_index(t.base.truncate())][channel_of(t.species)] += h2 as f32;
                                if let Some(w) = weight.get_mut(t.species) {
                                    w.0 += h2;
                                    w.1 += 1.0;
                                }
                            }
                        }
                        (density, weight)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("a coverage thread panicked")).collect()
        });
        let inv_area = (1.0 / (map.texel_m.x * map.texel_m.y)) as f32;
        for (density, weight) in partials {
            for (total, part) in map.density.iter_mut().zip(density) {
                for c in 0..CHANNELS {
                    total[c] += part[c] * inv_area;
                }
            }
            for (k, (h2, trees)) in weight.into_iter().enumerate() {
                map.species_weight[k] += h2;
                map.species_trees[k] += trees;
            }
        }
        map
    }

    /// The scatter's expected Σ h² per area, judged at each texel's centre.
    fn fill_expected(&mut self, layers: &[ScatterLayer], hm: &Heightmap) {
        let area = self.texel_m.x * self.texel_m.y;
        for j in 0..self.height {
            for i in 0..self.width {
                let xy = self.origin + (DVec2::new(i as f64, j as f64) + 0.5) * self.texel_m;
                let (z, slope) = (hm.height_at(xy), hm.slope_deg_at(xy));
                for l in layers {
                    if !(l.altitude_m.0..=l.altitude_m.1).contains(&z) || !(l.slope_deg.0..=l.slope_deg.1).contains(&slope) || hm.water_at(xy) {
                        continue;
                    }
                    let uv = (xy - hm.origin) / hm.size();
                    let mask = l.mask.as_ref().map_or(1.0, |m| m.at(uv.x, uv.y));
                    // E[h²] for h uniform in m·(1 ± v): m²·(1 + v²/3).
                    let h2 = l.height_m * l.height_m * (1.0 + l.height_variation * l.height_variation / 3.0);
                    let d = l.density_per_m2 * mask * h2;
                    self.density[j * self.width + i][channel_of(l.species)] += d as f32;
                    if let Some(w) = self.species_weight.get_mut(l.species) {
                        *w += d * area;
                        self.species_trees[l.species] += l.density_per_m2 * mask * area;
                    }
                }
            }
        }
    }

    /// The texel holding world position `xy` (clamped to the map).
    pub fn texel_index(&self, xy: DVec2) -> usize {
        let t = (xy - self.origin) / self.texel_m;
        let i = (t.x.max(0.0) as usize).min(self.width - 1);
        let j = (t.y.max(0.0) as usize).min(self.height - 1);
        j * self.width + i
    }

    /// Σ over the map of density × texel area, per channel: Σ h² of the trees counted.
    pub fn total(&self) -> [f64; CHANNELS] {
        let area = self.texel_m.x * self.texel_m.y;
        let mut sum = [0.0; CHANNELS];
        for d in &self.density {
            for c in 0..CHANNELS {
                sum[c] += f64::from(d[c]) * area;
            }
        }
        sum
    }
}

/// Texels east and north and their size for heightmap `hm`: as fine as `MIN_TEXEL_M`, at most
/// `MAX_SIDE` along a side, covering the heightmap's rectangle exactly.
fn grid(hm: &Heightmap) -> (usize, usize, DVec2) {
    let size = hm.size().max(DVec2::splat(1e-3));
    let texel = MIN_TEXEL_M.max(size.max_element() / MAX_SIDE as f64);
    let (w, h) = (((size.x / texel).ceil() as usize).clamp(1, MAX_SIDE), ((size.y / texel).ceil() as usize).clamp(1, MAX_SIDE));
    (w, h, size / DVec2::new(w as f64, h as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::scatter::{trees_in_region, DensityMask};

    fn flat(size: f64) -> Heightmap {
        Heightmap::from_rows_north_first(2, 2, &[100.0; 4], DVec2::ZERO, DVec2::splat(size))
    }

    fn layer(species: usize, per_ha: f64) -> ScatterLayer {
        ScatterLayer::uniform_for_tests(species, per_ha, 3)
    }

    #[test]
    fn the_map_holds_exactly_the_scattered_trees() {
        let hm = flat(3_000.0);
        let layers = [layer(0, 120.0), layer(1, 40.0), layer(5, 10.0)];
        let map = CoverageMap::build(&layers, &hm, 6);
        assert!(map.counted);
        assert_eq!((map.width, map.height), (94, 94), "texels of {:?}", map.texel_m);
        let trees = trees_in_region(&layers, &hm, DVec2::ZERO, DVec2::splat(3_000.0));
        let mut want = [0.0; CHANNELS];
        for t in &trees {
            want[channel_of(t.species)] += t.height * t.height;
        }
        let got = map.total();
        for c in 0..CHANNELS {
            assert!((got[c] - want[c]).abs() <= 1e-4 * want[c].max(1.0), "channel {c}: {} against {}", got[c], want[c]);
        }
        assert_eq!(want[2], 0.0);
        assert!((map.species_weight[5] - want[3]).abs() <= 1e-6 * want[3]);
        // Each texel of the box filter: its own trees, no others.
        let texel = map.texel_m;
        let (lo, hi) = (DVec2::new(10.0, 20.0) * texel, DVec2::new(11.0, 21.0) * texel);
        let own: f64 = trees.iter().filter(|t| t.species == 0 && t.base.x >= lo.x && t.base.x < hi.x && t.base.y >= lo.y && t.base.y < hi.y).map(|t| t.height * t.height).sum();
        let stored = f64::from(map.density[20 * map.width + 10][0]) * texel.x * texel.y;
        assert!((stored - own).abs() < 1e-3 * own.max(1.0), "{stored} against {own}");
    }

    #[test]
    fn where_the_scatter_places_no_tree_the_map_holds_none() {
        let hm = flat(2_000.0);
        // West half black: the mask's left column.
        let mask = DensityMask::from_values(2, 1, vec![0.0, 1.0]);
        let map = CoverageMap::build(&[ScatterLayer { mask: Some(mask), ..layer(0, 200.0) }], &hm, 1);
        let half = map.width / 2;
        for j in 0..map.height {
            for i in 0..map.width {
                let d = map.density[j * map.width + i][0];
                if i < half {
                    assert_eq!(d, 0.0, "texel {i}, {j}");
                }
            }
        }
        let east: f64 = (0..map.height).flat_map(|j| (half + 1..map.width).map(move |i| (i, j))).map(|(i, j)| f64::from(map.density[j * map.width + i][0])).sum();
        assert!(east > 0.0);
        assert_eq!(CoverageMap::build(&[], &hm, 1).total(), [0.0; CHANNELS]);
    }

    #[test]
    fn a_terrain_too_large_to_count_holds_the_expected_density() {
        let hm = flat(2_048.0);
        let layers = [layer(0, 300.0)];
        let counted = CoverageMap::build(&layers, &hm, 1);
        let expected = CoverageMap::build_counting_at_most(&layers, &hm, 1, 1_000.0);
        assert!(counted.counted && !expected.counted);
        let (a, b) = (counted.total()[0], expected.total()[0]);
        assert!((a - b).abs() < 0.03 * a, "counted {a}, expected {b}");
        // Texel by texel, the count scatters about the expectation by its Poisson noise.
        let mean = |m: &CoverageMap| m.density.iter().map(|d| f64::from(d[0])).sum::<f64>() / m.density.len() as f64;
        assert!((mean(&counted) - mean(&expected)).abs() < 0.03 * mean(&expected));
    }

    #[test]
    fn the_grid_is_bounded_on_huge_terrains_and_covers_tiny_ones() {
        let huge = flat(1.0e6);
        let (w, h, t) = grid(&huge);
        assert_eq!((w, h), (MAX_SIDE, MAX_SIDE));
        assert!((t.x * w as f64 - 1.0e6).abs() < 1e-6);
        let tiny = flat(10.0);
        assert_eq!(grid(&tiny).0, 1);
    }
}
