//! sylva's tree generator: a tapered trunk, recursive branches and alpha-tested leaf cards.
//!
//! Conifers keep the trunk to the top and grow whorls of drooping branches that shorten with
//! height, giving a cone; broadleaves fork from a short trunk into spreading branches whose
//! tips carry the leaves, giving a rounded crown. The same parameters and seed always give the
//! same tree.

use super::model::{MeshBuilder, TreeModel};
use crate::scenario::{Crown, ProceduralTree};
use glam::{Quat, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Sides of a branch's cross-section.
const SIDES: u32 = 6;
/// Leaf texture side, texels.
const LEAF_TEXELS: u32 = 64;

struct Generator<'a> {
    params: &'a ProceduralTree,
    rng: Pcg64Mcg,
    mesh: MeshBuilder,
    bark: Vec3,
    leaf: Vec3,
}

/// Builds the tree `params` describe, normalised to height 1.
pub fn generate(params: &ProceduralTree) -> TreeModel {
    let c = |v: (f64, f64, f64)| Vec3::new(v.0 as f32, v.1 as f32, v.2 as f32);
    let mut g = Generator {
        params,
        rng: Pcg64Mcg::seed_from_u64(params.seed),
        mesh: MeshBuilder::default(),
        bark: c(params.bark_color),
        leaf: c(params.leaf_color),
    };
    match params.crown {
        Crown::Conifer => g.conifer(),
        Crown::Broadleaf => g.broadleaf(),
    }
    let mut model = g.mesh.finish(leaf_texture(params.crown));
    model.normalize();
    model
}

/// Any unit vector perpendicular to `d`.
fn perpendicular(d: Vec3) -> Vec3 {
    let other = if d.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
    d.cross(other).normalize()
}

impl Generator<'_> {
    fn conifer(&mut self) {
        let levels = self.params.branch_levels;
        self.segment(Vec3::ZERO, Vec3::Z, 1.0, 0.018, 0.002);
        let whorls = 2 * self.params.branches;
        for w in 0..whorls {
            let h = 0.12 + 0.83 * (w as f32 + self.rng.random::<f32>() * 0.5) / whorls as f32;
            let length = 0.05 + 0.33 * (1.0 - h) / 0.88;
            let spin = self.rng.random::<f32>() * std::f32::consts::TAU;
            for k in 0..5 {
                let azimuth = spin + k as f32 * std::f32::consts::TAU / 5.0;
                let droop = -(0.15 + 0.25 * self.rng.random::<f32>());
                let dir = Vec3::new(azimuth.cos() * droop.cos(), azimuth.sin() * droop.cos(), droop.sin());
                self.grow(1, levels, Vec3::new(0.0, 0.0, h), dir, length, 0.008 * (1.2 - h));
            }
        }
        // A tuft of needles at the leader.
        self.leaves(Vec3::new(0.0, 0.0, 0.92), Vec3::Z, 0.08);
    }

    fn broadleaf(&mut self) {
        let levels = self.params.branch_levels;
        let trunk = 0.38;
        self.segment(Vec3::ZERO, Vec3::Z, trunk, 0.035, 0.022);
        let n = self.params.branches;
        for k in 0..n {
            let azimuth = k as f32 * 2.399_963 + self.rng.random::<f32>() * 0.4; // golden angle
            let tilt = 0.35 + 0.5 * self.rng.random::<f32>();
            let dir = Vec3::new(azimuth.cos() * tilt.sin(), azimuth.sin() * tilt.sin(), tilt.cos());
            let start = Vec3::new(0.0, 0.0, trunk * (0.75 + 0.25 * k as f32 / n as f32));
            let length = 0.42 * (0.85 + 0.3 * self.rng.random::<f32>());
            self.grow(1, levels, start, dir, length, 0.02);
        }
    }

    /// A branch of `level` (1 = on the trunk) and, recursively, its children; leaves at the
    /// last level.
    fn grow(&mut self, level: u32, levels: u32, start: Vec3, dir: Vec3, length: f32, radius: f32) {
        self.segment(start, dir, length, radius, radius * 0.45);
        if level >= levels {
            self.leaves(start, dir, length);
            return;
        }
        let conifer = self.params.crown == Crown::Conifer;
        let children = if conifer { (self.params.branches / 2).max(2) } else { self.params.branches.min(8) };
        let axis = perpendicular(dir);
        for c in 0..children {
            let t = if conifer { 0.25 + 0.7 * (c as f32 + 0.5) / children as f32 } else { 0.45 + 0.55 * (c as f32 + 1.0) / children as f32 };
            let spin = if conifer {
                // Conifer twigs stay near the branch's plane, alternating sides.
                if c % 2 == 0 { 0.0 } else { std::f32::consts::PI }
            } else {
                c as f32 * 2.399_963 + self.rng.random::<f32>()
            };
            let angle = if conifer { 0.9 } else { 0.5 + 0.4 * self.rng.random::<f32>() };
            let side = Quat::from_axis_angle(dir, spin) * axis;
            let mut child = (Quat::from_axis_angle(side, angle) * dir).normalize();
            if !conifer {
                // Broadleaf shoots turn a little towards the light.
                child = (child + Vec3::Z * 0.25).normalize();
            }
            let shrink = if conifer { 0.38 } else { 0.6 } * (0.85 + 0.3 * self.rng.random::<f32>());
            self.grow(level + 1, levels, start + dir * (length * t), child, length * shrink, radius * 0.5);
        }
        if conifer {
            self.leaves(start, dir, length);
        }
    }

    /// A tapered prism from `start` along `dir`.
    fn segment(&mut self, start: Vec3, dir: Vec3, length: f32, r0: f32, r1: f32) {
        let u = perpendicular(dir);
        let v = dir.cross(u);
        let end = start + dir * length;
        let base = self.mesh.vertices.len() as u32;
        for s in 0..SIDES {
            let a = s as f32 * std::f32::consts::TAU / SIDES as f32;
            let radial = u * a.cos() + v * a.sin();
            self.mesh.vertex(start + radial * r0, [0.0, 0.0], self.bark, false);
            self.mesh.vertex(end + radial * r1, [0.0, 1.0], self.bark * 1.1, false);
        }
        for s in 0..SIDES {
            let (a0, a1) = (base + 2 * s, base + 2 * ((s + 1) % SIDES));
            self.mesh.triangle(a0, a1, a0 + 1);
            self.mesh.triangle(a1, a1 + 1, a0 + 1);
        }
    }

    /// Leaf cards along the outer part of a branch.
    fn leaves(&mut self, start: Vec3, dir: Vec3, length: f32) {
        let size = self.params.leaf_size as f32;
        let conifer = self.params.crown == Crown::Conifer;
        for _ in 0..self.params.leaves_per_branch {
            let t = 0.3 + 0.7 * self.rng.random::<f32>();
            let random_dir = Vec3::new(self.rng.random::<f32>() - 0.5, self.rng.random::<f32>() - 0.5, self.rng.random::<f32>() - 0.5);
            let centre = start + dir * (length * t) + random_dir * size * 0.6;
            // Needle sprays lie along their twig; broad leaves face every way.
            let along = if conifer { (dir + random_dir * 0.3).normalize() } else { random_dir.try_normalize().unwrap_or(Vec3::X) };
            let across = perpendicular(along).lerp(random_dir, 0.5).try_normalize().unwrap_or(perpendicular(along));
            let across = (across - along * across.dot(along)).try_normalize().unwrap_or(perpendicular(along));
            let tint = 0.8 + 0.4 * self.rng.random::<f32>();
            let colour = self.leaf * tint;
            let (h, w) = (along * size * 0.5, across * size * 0.5);
            let corners = [centre - h - w, centre - h + w, centre + h + w, centre + h - w];
            let uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
            let ids: Vec<u32> = corners.iter().zip(uvs).map(|(&p, uv)| self.mesh.vertex(p, uv, colour, true)).collect();
            self.mesh.triangle(ids[0], ids[1], ids[2]);
            self.mesh.triangle(ids[0], ids[2], ids[3]);
        }
    }
}

/// The leaf card texture: a pointed oval with a midrib for broadleaves, a spray of needles
/// for conifers. White (the vertex albedo tints it), alpha cut-out.
pub fn leaf_texture(crown: Crown) -> image::RgbaImage {
    let n = LEAF_TEXELS as f32;
    image::RgbaImage::from_fn(LEAF_TEXELS, LEAF_TEXELS, |x, y| {
        let (u, v) = ((x as f32 + 0.5) / n, (y as f32 + 0.5) / n);
        let (inside, shade) = match crown {
            Crown::Broadleaf => {
                // v runs from the stem (1) to the tip (0); half-width peaks two thirds up.
                let s = 1.0 - v;
                let half_width = 0.42 * (s * std::f32::consts::PI).sin().powf(0.8) * (1.0 - 0.3 * s);
                let d = (u - 0.5).abs();
                (d < half_width && s > 0.04, if d < 0.02 { 0.75 } else { 1.0 - 0.25 * d / half_width.max(1e-3) })
            }
            Crown::Conifer => {
                // Needles fan out from the stem along the centre line.
                let d = (u - 0.5).abs();
                let phase = (v * 9.0).fract();
                let needle = (d * 2.0 - phase).abs() < 0.12 && d < 0.45;
                (needle || d < 0.03, 0.85 + 0.15 * phase)
            }
        };
        let g = (shade * 255.0) as u8;
        image::Rgba([g, g, g, if inside { 255 } else { 0 }])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(crown: Crown, seed: u64) -> ProceduralTree {
        ProceduralTree::new(crown, seed)
    }

    #[test]
    fn same_seed_same_tree_other_seed_other_tree() {
        let a = generate(&params(Crown::Broadleaf, 7));
        let b = generate(&params(Crown::Broadleaf, 7));
        let c = generate(&params(Crown::Broadleaf, 8));
        assert_eq!(a.vertices, b.vertices);
        assert_ne!(a.vertices, c.vertices);
    }

    #[test]
    fn trees_are_normalised_to_unit_height_standing_on_the_origin() {
        for crown in [Crown::Conifer, Crown::Broadleaf] {
            let m = generate(&params(crown, 1));
            let zs: Vec<f32> = m.vertices.iter().map(|v| v.position[2]).collect();
            let (lo, hi) = zs.iter().fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
            assert!(lo.abs() < 1e-5 && (hi - 1.0).abs() < 1e-5, "{crown:?}: {lo}..{hi}");
            assert!(m.vertices.iter().all(|v| v.position.iter().all(|c| c.is_finite())));
            assert!(m.triangle_count() > 1000, "{crown:?}: {} triangles", m.triangle_count());
        }
    }

    #[test]
    fn conifers_are_narrower_at_the_top() {
        let m = generate(&params(Crown::Conifer, 3));
        let width = |lo: f32, hi: f32| {
            m.vertices
                .iter()
                .filter(|v| (lo..hi).contains(&v.position[2]))
                .map(|v| v.position[0].hypot(v.position[1]))
                .fold(0.0f32, f32::max)
        };
        assert!(width(0.2, 0.4) > 2.0 * width(0.75, 0.95), "{} vs {}", width(0.2, 0.4), width(0.75, 0.95));
    }

    #[test]
    fn leaf_textures_have_holes_and_leaves() {
        for crown in [Crown::Conifer, Crown::Broadleaf] {
            let t = leaf_texture(crown);
            let opaque = t.pixels().filter(|p| p[3] == 255).count();
            let total = t.pixels().len();
            assert!(opaque > total / 10 && opaque < total * 9 / 10, "{crown:?}: {opaque}/{total}");
        }
    }
}
