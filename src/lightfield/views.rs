//! The view layout of a spherical light field: the upper hemisphere sampled at the lattice
//! points of a hemi-octahedral map, and the three views nearest any direction.
//!
//! A unit direction d (z up, z ≥ 0) maps to the diamond |u| + |v| ≤ 1 by
//! (u, v) = (d.x, d.y) / (|d.x| + |d.y| + d.z). Views sit at the points (i/N, j/N) with
//! |i| + |j| ≤ N: 2N(N+1)+1 of them, 181 for N = 9. Each lattice square is split along its
//! anti-diagonal (mirrored per quadrant), which matches the diamond's edges, so every direction
//! lies in exactly one triangle of three views, weighted by its barycentric coordinates.
//! Everything is analytic; `shaders/views.inc.wgsl` is the same code on the GPU.

use glam::{DVec2, DVec3};

/// A view layout of resolution N (views along a half-diagonal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ViewLayout {
    /// Lattice resolution N ≥ 1.
    pub n: u32,
}

/// Three views and their weights (w ≥ 0, Σw = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewWeights {
    /// View indices.
    pub views: [u32; 3],
    /// Barycentric weights.
    pub weights: [f64; 3],
}

impl ViewWeights {
    /// The view of the largest weight, the first of equals: `nearest_view` in
    /// shaders/reconstruct.inc.wgsl, whose choice the CPU's copies of the shaders must make.
    pub fn nearest(&self) -> u32 {
        let mut best = 0;
        for i in 1..3 {
            if self.weights[i] > self.weights[best] {
                best = i;
            }
        }
        self.views[best]
    }
}

/// A view's orthonormal camera frame: `back` points from the tree towards the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewBasis {
    /// Image x axis.
    pub right: DVec3,
    /// Image y axis (up in the image).
    pub up: DVec3,
    /// Towards the camera; the camera looks along −back.
    pub back: DVec3,
}

/// Clamps a direction onto the upper hemisphere: below the horizon it is pushed onto the
/// equator; straight down becomes east.
pub fn clamp_to_hemisphere(d: DVec3) -> DVec3 {
    if d.z >= 0.0 {
        return d.normalize_or(DVec3::Z);
    }
    let h = DVec3::new(d.x, d.y, 0.0);
    if h.length_squared() < 1e-24 { DVec3::X } else { h.normalize() }
}

/// Hemi-octahedral coordinates of a direction (clamped to the hemisphere first).
pub fn to_octahedral(d: DVec3) -> DVec2 {
    let d = clamp_to_hemisphere(d);
    let s = d.x.abs() + d.y.abs() + d.z;
    DVec2::new(d.x, d.y) / s
}

/// The direction of hemi-octahedral coordinates in the diamond.
pub fn from_octahedral(p: DVec2) -> DVec3 {
    DVec3::new(p.x, p.y, (1.0 - p.x.abs() - p.y.abs()).max(0.0)).normalize()
}

impl ViewLayout {
    /// The paper's layout: N = 9, 181 views.
    pub const PAPER: ViewLayout = ViewLayout { n: 9 };

    /// Number of views, 2N(N+1)+1.
    pub fn count(&self) -> u32 {
        2 * self.n * (self.n + 1) + 1
    }

    /// Index of lattice point (i, j), |i| + |j| ≤ N: rows j = −N..N, each row i ascending.
    pub fn index(&self, i: i32, j: i32) -> u32 {
        let n = self.n as i32;
        debug_assert!(i.abs() + j.abs() <= n);
        let k = j + n; // row 0..2N
        let offset = if k <= n { k * k } else { (n + 1) * (n + 1) + (k - n - 1) * (3 * n + 1 - k) };
        (offset + i + (n - j.abs())) as u32
    }

    /// Lattice point of a view index (inverse of [`index`](Self::index)).
    pub fn lattice(&self, index: u32) -> (i32, i32) {
        let n = self.n as i32;
        let mut first = 0u32;
        for j in -n..=n {
            let width = (2 * (n - j.abs()) + 1) as u32;
            if index < first + width {
                return ((index - first) as i32 - (n - j.abs()), j);
            }
            first += width;
        }
        panic!("view index {index} out of range for N = {}", self.n);
    }

    /// Direction of a view (unit, z ≥ 0).
    pub fn direction(&self, index: u32) -> DVec3 {
        let (i, j) = self.lattice(index);
        from_octahedral(DVec2::new(f64::from(i), f64::from(j)) / f64::from(self.n))
    }

    /// The three views around a direction, with barycentric weights.
    pub fn weights(&self, d: DVec3) -> ViewWeights {
        let n = f64::from(self.n);
        let p = to_octahedral(d) * n;
        let (sx, sy) = (if p.x < 0.0 { -1 } else { 1 }, if p.y < 0.0 { -1 } else { 1 });
        let (a, b) = (p.x.abs().min(n), p.y.abs().min(n));
        let (mut i, mut j) = ((a.floor() as i32).min(self.n as i32 - 1), (b.floor() as i32).min(self.n as i32 - 1));
        // On the diamond's edge (a + b = N) the lower-left triangle of cell (i, j) would reach
        // outside: step back one cell, where the point is that triangle's far edge.
        if i + j > self.n as i32 - 1 {
            if i > 0 { i -= 1 } else { j -= 1 }
        }
        let (fu, fv) = (a - f64::from(i), b - f64::from(j));
        let lattice = |di: i32, dj: i32| self.index(sx * (i + di), sy * (j + dj));
        // The upper-right triangle exists only inside the diamond: i + j + 2 ≤ N.
        if fu + fv > 1.0 && i + j + 2 <= self.n as i32 {
            ViewWeights {
                views: [lattice(1, 1), lattice(1, 0), lattice(0, 1)],
                weights: [fu + fv - 1.0, 1.0 - fv, 1.0 - fu],
            }
        } else {
            let w0 = (1.0 - fu - fv).max(0.0);
            let scale = if fu + fv > 0.0 { (1.0 - w0) / (fu + fv) } else { 0.0 };
            ViewWeights { views: [lattice(0, 0), lattice(1, 0), lattice(0, 1)], weights: [w0, fu * scale, fv * scale] }
        }
    }

    /// The camera frame of a view.
    pub fn basis(&self, index: u32) -> ViewBasis {
        view_basis(self.direction(index))
    }

    /// The directions of all 4N² lattice triangles' centroids: where reconstruction error
    /// peaks, farthest from every view.
    pub fn triangle_midpoints(&self) -> Vec<DVec3> {
        let n = self.n as i32;
        let mut quadrant = Vec::new();
        for j in 0..n {
            for i in 0..n - j {
                quadrant.push(DVec2::new(f64::from(i) + 1.0 / 3.0, f64::from(j) + 1.0 / 3.0));
                if i + j + 2 <= n {
                    quadrant.push(DVec2::new(f64::from(i) + 2.0 / 3.0, f64::from(j) + 2.0 / 3.0));
                }
            }
        }
        let mut out = Vec::with_capacity(4 * quadrant.len());
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            out.extend(quadrant.iter().map(|p| from_octahedral(DVec2::new(sx * p.x, sy * p.y) / f64::from(n))));
        }
        out
    }
}

/// The camera frame looking along −`back`: right = z × back (x at the zenith), up = back × right.
pub fn view_basis(back: DVec3) -> ViewBasis {
    let h = DVec3::new(-back.y, back.x, 0.0);
    let right = if h.length_squared() < 1e-18 { DVec3::X } else { h.normalize() };
    let up = back.cross(right);
    ViewBasis { right, up, back }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn directions() -> Vec<DVec3> {
        let mut out = vec![
            DVec3::Z,
            DVec3::X,
            -DVec3::Y,
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.3, -0.2, -0.5),
            -DVec3::Z,
            DVec3::new(1e-17, 0.0, 1.0),
            DVec3::new(-1.0, 1e-12, 1e-12),
            // On the diamond's edge between lattice points (a + b = N with a, b integers).
            DVec3::new(-0.12403473458920844, -0.9922778767136675, 0.0),
            DVec3::new(1.0 / 9.0, 8.0 / 9.0, 0.0),
        ];
        for k in 0..2000 {
            let (a, b) = (k as f64 * 0.618_034, k as f64 * 0.414_213);
            out.push(DVec3::new((a * std::f64::consts::TAU).cos() * (b * 3.1).sin(), (a * std::f64::consts::TAU).sin() * (b * 3.1).sin(), (b * 3.1).cos()));
        }
        out
    }

    #[test]
    fn counts_match_the_paper() {
        assert_eq!(ViewLayout::PAPER.count(), 181);
        for n in [1, 4, 6, 9, 12] {
            let l = ViewLayout { n };
            let mut seen = vec![false; l.count() as usize];
            for j in -(n as i32)..=n as i32 {
                for i in -(n as i32 - j.abs())..=(n as i32 - j.abs()) {
                    let k = l.index(i, j);
                    assert!(!seen[k as usize], "index {k} twice");
                    seen[k as usize] = true;
                    assert_eq!(l.lattice(k), (i, j));
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
    }

    #[test]
    fn weights_are_a_partition_of_unity_everywhere() {
        for n in [1, 4, 9, 12] {
            let l = ViewLayout { n };
            for d in directions() {
                let w = l.weights(d);
                let sum: f64 = w.weights.iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "N={n} {d}: sum {sum}");
                assert!(w.weights.iter().all(|&x| (0.0..=1.0 + 1e-12).contains(&x) && x.is_finite()), "{d}: {w:?}");
                assert!(w.views.iter().all(|&v| v < l.count()), "N={n} {d}: {w:?}");
                for v in w.views {
                    let (i, j) = l.lattice(v);
                    assert!(i.abs() + j.abs() <= n as i32);
                }
            }
        }
    }

    #[test]
    fn a_lattice_direction_puts_all_weight_on_its_view() {
        let l = ViewLayout::PAPER;
        for k in 0..l.count() {
            let w = l.weights(l.direction(k));
            let on_k: f64 = w.views.iter().zip(w.weights).filter(|(v, _)| **v == k).map(|(_, x)| x).sum();
            assert!((on_k - 1.0).abs() < 1e-9, "view {k} {:?}: {w:?}", l.lattice(k));
        }
    }

    #[test]
    fn weights_interpolate_the_direction() {
        // Inside a triangle the weighted lattice points reproduce the octahedral point.
        let l = ViewLayout { n: 6 };
        for d in directions().into_iter().filter(|d| d.z > 0.0) {
            let w = l.weights(d);
            let p: DVec2 = w.views.iter().zip(w.weights).map(|(&v, x)| {
                let (i, j) = l.lattice(v);
                DVec2::new(f64::from(i), f64::from(j)) * x
            }).sum::<DVec2>() / 6.0;
            assert!((p - to_octahedral(d)).length() < 1e-9, "{d}");
        }
    }

    #[test]
    fn below_the_horizon_clamps_to_the_equator() {
        let l = ViewLayout::PAPER;
        assert_eq!(l.weights(DVec3::new(1.0, 0.0, -0.7)), l.weights(DVec3::X));
        assert!(to_octahedral(-DVec3::Z).is_finite());
    }

    #[test]
    fn view_bases_are_orthonormal_and_right_handed() {
        let l = ViewLayout::PAPER;
        for k in 0..l.count() {
            let b = l.basis(k);
            assert!((b.right.cross(b.up) - b.back).length() < 1e-12, "view {k}");
            assert!(b.right.dot(b.up).abs() < 1e-12 && (b.right.length() - 1.0).abs() < 1e-12);
        }
        assert_eq!(l.basis(l.index(0, 0)).right, DVec3::X);
    }

    #[test]
    fn triangle_midpoints_avoid_views() {
        let l = ViewLayout { n: 4 };
        let mids = l.triangle_midpoints();
        assert_eq!(mids.len(), 4 * 4 * 4, "4N² triangles fill the diamond");
        for d in mids {
            let w = l.weights(d).weights;
            assert!(w.iter().all(|&x| (x - 1.0 / 3.0).abs() < 1e-9), "{d}: {w:?}");
        }
    }
}
