//! Streaming the scattered forest around the camera: only tiles near it live in memory.
//!
//! Each update makes the missing tiles within the radius, nearest first and at most `budget`
//! of them (so no frame pays for a whole new neighbourhood), and drops the tiles beyond 1.5×
//! the radius (the margin stops tiles at the edge from being made and dropped over and over).
//! The trees of a tile are exactly `scatter::tile_trees`', whatever the order of updates.

use super::scatter::{tile_trees, ScatterLayer, TILE_M};
use crate::scene::Tree;
use crate::terrain::Heightmap;
use glam::DVec2;
use std::collections::HashMap;

/// The live tiles of every layer.
#[derive(Debug, Default)]
pub struct TileCache {
    tiles: HashMap<(usize, i64, i64), Vec<Tree>>,
}

/// Distance from `p` to the nearest point of tile (tx, ty).
fn tile_distance(p: DVec2, tx: i64, ty: i64) -> f64 {
    let lo = DVec2::new(tx as f64, ty as f64) * TILE_M;
    p.clamp(lo, lo + DVec2::splat(TILE_M)).distance(p)
}

impl TileCache {
    /// Brings the cache to the tiles within `radius` of `eye`, making at most `budget` new
    /// tiles; returns how many were made.
    pub fn update(&mut self, layers: &[ScatterLayer], hm: &Heightmap, eye: DVec2, radius: f64, budget: usize) -> usize {
        self.tiles.retain(|&(_, tx, ty), _| tile_distance(eye, tx, ty) <= 1.5 * radius);
        if radius <= 0.0 || layers.is_empty() {
            return 0;
        }
        // Only tiles over the terrain can hold trees.
        let (lo, hi) = (hm.origin, hm.origin + hm.size());
        let reach = DVec2::splat(radius);
        let (t0, t1) = (super::scatter::tile_of((eye - reach).max(lo)), super::scatter::tile_of((eye + reach).min(hi)));
        let mut missing = Vec::new();
        for ty in t0.1..=t1.1 {
            for tx in t0.0..=t1.0 {
                let d = tile_distance(eye, tx, ty);
                if d <= radius {
                    for layer in 0..layers.len() {
                        if !self.tiles.contains_key(&(layer, tx, ty)) {
                            missing.push((d, layer, tx, ty));
                        }
                    }
                }
            }
        }
        missing.sort_by(|a, b| a.0.total_cmp(&b.0));
        let made = missing.len().min(budget);
        for &(_, layer, tx, ty) in &missing[..made] {
            self.tiles.insert((layer, tx, ty), tile_trees(&layers[layer], layer, hm, (tx, ty)));
        }
        made
    }

    /// Every live tree.
    pub fn trees(&self) -> impl Iterator<Item = &Tree> {
        self.tiles.values().flatten()
    }

    /// Live tiles (per layer).
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// Live trees.
    pub fn tree_count(&self) -> usize {
        self.tiles.values().map(Vec::len).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> (Heightmap, Vec<ScatterLayer>) {
        let hm = Heightmap::from_rows_north_first(2, 2, &[0.0; 4], DVec2::ZERO, DVec2::splat(20_000.0));
        let layer = ScatterLayer {
            species: 0,
            density_per_m2: 0.01,
            slope_deg: (0.0, 90.0),
            altitude_m: (-1.0, 1.0),
            mask: None,
            height_m: 10.0,
            height_variation: 0.0,
            seed: 5,
        };
        (hm, vec![layer])
    }

    #[test]
    fn memory_follows_the_camera_not_the_world() {
        let (hm, layers) = world();
        let mut cache = TileCache::default();
        let mut most = 0;
        // Fly 18 km east: the world holds 4 million trees, the cache only those nearby.
        for k in 0..=90 {
            let eye = DVec2::new(1_000.0 + 200.0 * k as f64, 10_000.0);
            cache.update(&layers, &hm, eye, 1_000.0, 1_000);
            most = most.max(cache.tree_count());
        }
        let near_area = std::f64::consts::PI * 1_500.0f64.powi(2) + 4.0 * 1_500.0 * TILE_M;
        assert!((most as f64) < 0.01 * near_area * 1.5, "at most {most} trees live");
        assert!(cache.trees().all(|t| (t.base.x - 19_000.0).abs() < 2_000.0));
    }

    #[test]
    fn the_budget_bounds_the_work_per_update_and_the_result_is_the_same() {
        let (hm, layers) = world();
        let eye = DVec2::new(5_000.0, 5_000.0);
        let mut slow = TileCache::default();
        let mut updates = 0;
        while slow.update(&layers, &hm, eye, 800.0, 3) > 0 {
            updates += 1;
            assert!(updates < 1_000);
        }
        let mut fast = TileCache::default();
        fast.update(&layers, &hm, eye, 800.0, usize::MAX);
        // The streamed trees are exactly those `sylva scatter` exports for the same ground.
        let exported = super::super::scatter::trees_in_region(&layers, &hm, DVec2::ZERO, DVec2::splat(20_000.0));
        let exported: std::collections::HashSet<_> = exported.iter().map(|t| (t.base.x.to_bits(), t.base.y.to_bits())).collect();
        assert!(fast.trees().all(|t| exported.contains(&(t.base.x.to_bits(), t.base.y.to_bits()))));
        assert!(updates > 5, "{updates} updates of at most 3 tiles");
        let key = |t: &Tree| (t.base.x.to_bits(), t.base.y.to_bits());
        let (mut a, mut b): (Vec<_>, Vec<_>) = (slow.trees().map(key).collect(), fast.trees().map(key).collect());
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }
}
