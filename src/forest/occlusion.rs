//! Self-occlusion δ of a tree: the fraction of the sky a point sees through the tree itself.
//!
//! The model's surfaces are spread into a voxel grid as a density of leaf area per volume;
//! from every vertex, rays towards the sky accumulate optical depth through it, and δ is the
//! cosine-weighted mean transmittance exp(−τ). This is the δ_v of the sky term (DESIGN.md,
//! Lighting), baked into every view and drawn on the mesh alike.

use super::model::TreeModel;
use glam::{UVec3, Vec3};

/// Voxels per side of the density grid.
const GRID: u32 = 32;
/// Sky directions per vertex.
const DIRECTIONS: usize = 24;
/// Extinction per unit of leaf area density: 0.5 is the projection of randomly oriented
/// leaves (Ross's G function).
const EXTINCTION: f32 = 0.5;
/// Fraction of a leaf card that is leaf (the rest is cut out by its alpha).
const LEAF_FILL: f32 = 0.5;

/// Fibonacci directions on the upper hemisphere, with their cosine weights.
fn sky_directions() -> Vec<(Vec3, f32)> {
    (0..DIRECTIONS)
        .map(|k| {
            let z = 1.0 - (k as f32 + 0.5) / DIRECTIONS as f32;
            let r = (1.0 - z * z).sqrt();
            let a = k as f32 * 2.399_963;
            (Vec3::new(r * a.cos(), r * a.sin(), z), z)
        })
        .collect()
}

/// Computes every vertex's `occlusion`.
pub fn compute_occlusion(model: &mut TreeModel) {
    let (lo, hi) = model.vertices.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), v| {
        (lo.min(Vec3::from(v.position)), hi.max(Vec3::from(v.position)))
    });
    let extent = (hi - lo).max(Vec3::splat(1e-3)) * 1.02;
    let lo = (lo + hi) * 0.5 - extent * 0.5;
    let voxel = extent / GRID as f32;
    let cell = |p: Vec3| -> Option<UVec3> {
        let g = (p - lo) / voxel;
        (g.cmpge(Vec3::ZERO).all() && g.cmplt(Vec3::splat(GRID as f32)).all()).then(|| g.as_uvec3())
    };
    let index = |c: UVec3| ((c.z * GRID + c.y) * GRID + c.x) as usize;
    let mut density = vec![0.0f32; (GRID * GRID * GRID) as usize];
    let step = voxel.min_element();
    for t in model.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| model.vertices[i as usize]);
        let (pa, pb, pc) = (Vec3::from(a.position), Vec3::from(b.position), Vec3::from(c.position));
        let area = 0.5 * (pb - pa).cross(pc - pa).length();
        let fill = if a.textured > 0.5 { LEAF_FILL } else { 1.0 };
        // Enough samples that large triangles spread over the voxels they cross.
        let samples = ((area / (step * step) * 4.0).ceil() as u32).clamp(1, 64);
        for s in 0..samples {
            let (u, v) = (((s as f32 + 0.5) * 0.618_034).fract(), ((s as f32 + 0.5) / samples as f32).sqrt());
            let p = pa + (pb - pa) * (v * (1.0 - u)) + (pc - pa) * (v * u);
            if let Some(c) = cell(p) {
                density[index(c)] += area * fill / samples as f32;
            }
        }
    }
    let volume = voxel.x * voxel.y * voxel.z;
    for d in &mut density {
        *d *= EXTINCTION / volume;
    }
    let dirs = sky_directions();
    let total_weight: f32 = dirs.iter().map(|d| d.1).sum();
    for v in &mut model.vertices {
        let p = Vec3::from(v.position);
        let mut seen = 0.0;
        for &(dir, weight) in &dirs {
            // Start a voxel out, so a surface does not occlude itself.
            let mut q = p + dir * step;
            let mut tau = 0.0;
            while let Some(c) = cell(q) {
                tau += density[index(c)] * step;
                q += dir * step;
            }
            seen += weight * (-tau).exp();
        }
        v.occlusion = (seen / total_weight).clamp(0.0, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::procedural::generate;
    use crate::scenario::{Crown, ProceduralTree};

    #[test]
    fn crowns_are_darker_inside_than_outside() {
        let mut m = generate(&ProceduralTree::new(Crown::Broadleaf, 2));
        compute_occlusion(&mut m);
        assert!(m.vertices.iter().all(|v| (0.0..=1.0).contains(&v.occlusion)));
        // The trunk's foot sits under the whole crown; the highest leaves see open sky.
        let foot = m.vertices.iter().filter(|v| v.position[2] < 0.05).map(|v| v.occlusion).fold(0.0f32, f32::max);
        let top = m.vertices.iter().filter(|v| v.position[2] > 0.95).map(|v| v.occlusion).fold(0.0f32, f32::max);
        assert!(foot < 0.8 * top, "foot {foot} vs top {top}");
    }
}
