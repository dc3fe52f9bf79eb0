//! A mesh's views rasterised on the CPU: each view's silhouette coverage and the albedo and
//! sky visibility of what it shows, which is all the far-field statistics read
//! (`far_field::FarField::from_mesh`). A species drawn as geometry needs no light field for
//! its pixels, so `--trees geometry` bakes none, and its far field comes from here instead.
//!
//! The views frame the bounding sphere exactly as the bake's do (`vs_bake` in
//! shaders/tree_mesh.wgsl): x = p·right, y = p·up over [-1, 1], the nearest surface the one
//! with the largest p·back, and a texel covered where its centre lies on a triangle whose
//! texture is not cut out there (alpha under 0.5, as `model_albedo`).

use super::views::{ViewBasis, ViewLayout};
use crate::forest::model::{Bounds, TreeModel, TreeVertex};
use glam::{Vec2, Vec3};

/// Most texels a side of the views rasterised (the bake's own resolution where lower): the
/// statistics are sums over a view, which a coarser raster estimates as well, and the CPU pays
/// for every texel of every view.
pub const MAX_RESOLUTION: u32 = 128;

/// Most triangle-views the far-field statistics rasterise for one species: about 8 s at 128²
/// on this 2-core machine (the demo's spruce, 25,000 triangles in 181 views, takes 0.74 s).
/// Unlike a bake the statistics are not cached, so a flight drawn as meshes pays them at
/// every start.
pub const MAX_TRIANGLE_VIEWS: u64 = 50_000_000;

/// The views to rasterise a mesh of `triangles` in: `layout`'s own, or, for a mesh too large
/// for [`MAX_TRIANGLE_VIEWS`] of them, the finest coarser lattice within it, down to N = 4 (41
/// views, zenith angles 22.5° apart: `tests/impostors.rs` measures what that costs the
/// statistics). The largest species a scenario may hold, 4 M triangles, takes 164 M
/// triangle-views: about half a minute at the spruce's rate (6 M a second on 2 cores).
pub fn statistics_layout(layout: ViewLayout, triangles: u64) -> ViewLayout {
    let mut n = layout.n;
    while n > 4 && u64::from(ViewLayout { n }.count()) * triangles > MAX_TRIANGLE_VIEWS {
        n -= 1;
    }
    ViewLayout { n }
}

/// What one view shows, summed over its texels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ViewSums {
    /// Covered texels.
    pub covered: f64,
    /// Texels in the view (resolution²).
    pub texels: f64,
    /// Linear albedo summed over covered texels.
    pub albedo: [f64; 3],
    /// Sky visibility δ summed over covered texels.
    pub occlusion: f64,
}

/// A reusable raster of `resolution`² texels: depth, albedo and δ of the nearest surface.
pub struct MeshRaster {
    resolution: usize,
    depth: Vec<f32>,
    albedo: Vec<[f32; 3]>,
    occlusion: Vec<f32>,
    /// The model texture's texels in linear colour (alpha kept as it is).
    texture: Vec<[f32; 4]>,
    texture_size: (usize, usize),
}

impl MeshRaster {
    /// A raster for `model`'s views at `resolution` texels a side.
    pub fn new(model: &TreeModel, resolution: u32) -> Self {
        let resolution = resolution.max(1) as usize;
        let n = resolution * resolution;
        let lut: [f32; 256] = std::array::from_fn(|i| super::textures::srgb_to_linear(i as u8));
        let texture = model.texture.pixels().map(|p| [lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize], f32::from(p[3]) / 255.0]).collect();
        MeshRaster {
            resolution,
            depth: vec![f32::NEG_INFINITY; n],
            albedo: vec![[0.0; 3]; n],
            occlusion: vec![0.0; n],
            texture,
            texture_size: (model.texture.width() as usize, model.texture.height() as usize),
        }
    }

    /// Rasterises `model` seen along −`basis.back` within the sphere `bounds`, and sums what
    /// the view shows.
    pub fn view(&mut self, model: &TreeModel, bounds: Bounds, basis: &ViewBasis) -> ViewSums {
        self.depth.fill(f32::NEG_INFINITY);
        let axes = [basis.right, basis.up, basis.back].map(|a| a.as_vec3());
        let res = self.resolution as f32;
        // Texel space: x right, y down, z towards the viewer (nearest is largest).
        let project = |v: &TreeVertex| {
            let p = (Vec3::from(v.position) - bounds.center) / bounds.radius;
            Vec3::new((p.dot(axes[0]) + 1.0) * 0.5 * res, (1.0 - p.dot(axes[1])) * 0.5 * res, p.dot(axes[2]))
        };
        for tri in model.indices.chunks_exact(3) {
            let v = [tri[0], tri[1], tri[2]].map(|i| &model.vertices[i as usize]);
            self.triangle(v, v.map(project));
        }
        let mut sums = ViewSums { texels: (self.resolution * self.resolution) as f64, ..ViewSums::default() };
        for (i, _) in self.depth.iter().enumerate().filter(|(_, d)| d.is_finite()) {
            sums.covered += 1.0;
            for k in 0..3 {
                sums.albedo[k] += f64::from(self.albedo[i][k]);
            }
            sums.occlusion += f64::from(self.occlusion[i]);
        }
        sums
    }

    /// Draws one triangle (vertices `v`, at texel-space points `p`) over the nearer surfaces.
    fn triangle(&mut self, v: [&TreeVertex; 3], p: [Vec3; 3]) {
        let edge = |a: Vec3, b: Vec3, x: f32, y: f32| (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x);
        let area = edge(p[0], p[1], p[2].x, p[2].y);
        if !area.is_finite() || area.abs() < 1e-12 {
            return;
        }
        let last = self.resolution as f32 - 1.0;
        let lo = |k: usize| (p[0][k].min(p[1][k]).min(p[2][k]) - 0.5).ceil().clamp(0.0, last + 1.0) as usize;
        let hi = |k: usize| (p[0][k].max(p[1][k]).max(p[2][k]) - 0.5).floor().clamp(-1.0, last) as i64;
        let (x0, x1, y0, y1) = (lo(0), hi(0), lo(1), hi(1));
        for y in y0 as i64..=y1 {
            let cy = y as f32 + 0.5;
            for x in x0 as i64..=x1 {
                let cx = x as f32 + 0.5;
                // Barycentric weights of the texel centre; inside when all share the area's sign.
                let w = [edge(p[1], p[2], cx, cy) / area, edge(p[2], p[0], cx, cy) / area, edge(p[0], p[1], cx, cy) / area];
                if w.iter().any(|&w| w < 0.0) {
                    continue;
                }
                let i = y as usize * self.resolution + x as usize;
                let z = w[0] * p[0].z + w[1] * p[1].z + w[2] * p[2].z;
                if z <= self.depth[i] {
                    continue;
                }
                let mix3 = |f: &dyn Fn(&TreeVertex) -> Vec3| w[0] * f(v[0]) + w[1] * f(v[1]) + w[2] * f(v[2]);
                let mut albedo = mix3(&|t| Vec3::from(t.albedo));
                let textured = w[0] * v[0].textured + w[1] * v[1].textured + w[2] * v[2].textured;
                if textured > 0.5 {
                    let uv = w[0] * Vec2::from(v[0].uv) + w[1] * Vec2::from(v[1].uv) + w[2] * Vec2::from(v[2].uv);
                    let t = self.texel(uv);
                    if t[3] < 0.5 {
                        continue;
                    }
                    albedo *= Vec3::new(t[0], t[1], t[2]);
                }
                self.depth[i] = z;
                self.albedo[i] = albedo.to_array();
                self.occlusion[i] = w[0] * v[0].occlusion + w[1] * v[1].occlusion + w[2] * v[2].occlusion;
            }
        }
    }

    /// The texture's nearest texel at `uv`, clamped to its edges (the model sampler's address
    /// mode).
    fn texel(&self, uv: Vec2) -> [f32; 4] {
        let (w, h) = self.texture_size;
        let x = ((uv.x * w as f32).floor().max(0.0) as usize).min(w.saturating_sub(1));
        let y = ((uv.y * h as f32).floor().max(0.0) as usize).min(h.saturating_sub(1));
        self.texture.get(y * w + x).copied().unwrap_or([1.0; 4])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_meshes_are_rasterised_in_fewer_views() {
        let paper = ViewLayout::PAPER;
        // The demo's spruce keeps all 181 views.
        assert_eq!(statistics_layout(paper, 24_992), paper);
        // 1 M triangles: the finest lattice within the budget (N = 4, 41 views).
        let million = statistics_layout(paper, 1_000_000);
        assert_eq!(million.n, 4);
        assert!(u64::from(million.count()) * 1_000_000 <= MAX_TRIANGLE_VIEWS && u64::from(ViewLayout { n: 5 }.count()) * 1_000_000 > MAX_TRIANGLE_VIEWS);
        // The largest species a scenario may hold (4 M triangles) stops at 41 views.
        assert_eq!(statistics_layout(paper, 4_000_000).count(), 41);
        // A coarse layout stays as it is.
        assert_eq!(statistics_layout(ViewLayout { n: 2 }, 4_000_000).n, 2);
    }
    use crate::lightfield::views::view_basis;
    use glam::DVec3;

    /// A square of side `side` in the plane z = `z` (model units), of `albedo` and δ
    /// `occlusion`, its texture coordinates spanning [0, 1]² when `textured`.
    fn square(side: f32, z: f32, albedo: [f32; 3], occlusion: f32, textured: bool) -> (Vec<TreeVertex>, Vec<u32>) {
        let h = side / 2.0;
        let corners = [(-h, -h, 0.0, 0.0), (h, -h, 1.0, 0.0), (h, h, 1.0, 1.0), (-h, h, 0.0, 1.0)];
        let vertices = corners
            .iter()
            .map(|&(x, y, u, v)| TreeVertex { position: [x, y, z], uv: [u, v], albedo, textured: if textured { 1.0 } else { 0.0 }, occlusion })
            .collect();
        (vertices, vec![0, 1, 2, 0, 2, 3])
    }

    fn model(parts: &[(Vec<TreeVertex>, Vec<u32>)], texture: image::RgbaImage) -> TreeModel {
        let mut m = TreeModel { vertices: Vec::new(), indices: Vec::new(), texture };
        for (v, i) in parts {
            let first = m.vertices.len() as u32;
            m.vertices.extend(v);
            m.indices.extend(i.iter().map(|k| k + first));
        }
        m
    }

    const SPHERE: Bounds = Bounds { center: Vec3::ZERO, radius: 1.0 };

    #[test]
    fn a_square_seen_from_above_covers_its_share_of_the_view() {
        // Half the sphere's square a side: a quarter of the view.
        let m = model(&[square(1.0, 0.0, [0.2, 0.4, 0.6], 0.7, false)], image::RgbaImage::new(1, 1));
        let sums = MeshRaster::new(&m, 64).view(&m, SPHERE, &view_basis(DVec3::Z));
        assert_eq!(sums.texels, 4096.0);
        assert_eq!(sums.covered, 1024.0, "{sums:?}");
        let mean = sums.albedo.map(|a| a / sums.covered);
        assert!((mean[0] - 0.2).abs() < 1e-6 && (mean[2] - 0.6).abs() < 1e-6 && (sums.occlusion / sums.covered - 0.7).abs() < 1e-6);
        // Edge on, it covers nothing.
        assert_eq!(MeshRaster::new(&m, 64).view(&m, SPHERE, &view_basis(DVec3::X)).covered, 0.0);
    }

    #[test]
    fn the_texture_cuts_out_and_tints_and_the_nearest_surface_shows() {
        // A texture whose left half is cut out (alpha 0) and right half sRGB 188 grey.
        let texture = image::RgbaImage::from_fn(8, 8, |x, _| if x < 4 { image::Rgba([255, 0, 0, 0]) } else { image::Rgba([188, 188, 188, 255]) });
        let cut = square(1.0, 0.2, [1.0, 1.0, 1.0], 0.5, true);
        let below = square(1.0, -0.2, [0.1, 0.1, 0.1], 0.1, false);
        let m = model(&[below, cut], texture);
        let sums = MeshRaster::new(&m, 64).view(&m, SPHERE, &view_basis(DVec3::Z));
        // The square below shows through the cut-out half: the whole square is covered, half
        // by each, whichever order the triangles come in.
        assert_eq!(sums.covered, 1024.0);
        let grey = f64::from(crate::lightfield::textures::srgb_to_linear(188));
        assert!((sums.albedo[0] - 512.0 * (grey + 0.1)).abs() < 1e-3, "{sums:?}");
        assert!((sums.occlusion - 512.0 * (0.5 + 0.1)).abs() < 1e-3, "{sums:?}");
        // From below, the plain square hides the textured one.
        let under = MeshRaster::new(&m, 64).view(&m, SPHERE, &view_basis(-DVec3::Z));
        assert!((under.albedo[0] - 1024.0 * 0.1).abs() < 1e-3, "{under:?}");
    }
}
