//! A species' far-field statistics, read from its light field (or, for a species drawn as
//! geometry with none baked, from the same views of its mesh rasterised on the CPU): what the
//! terrain's canopy layer needs to draw a forest of it too far away for impostors.
//!
//! - The silhouette area of a tree of height 1 by view zenith angle: each baked view is an
//!   orthographic picture of the bounding sphere's square (side 2r), so its coverage × (2r)²
//!   is the crown's projected area seen from that direction. Averaged over azimuth into bins
//!   of 10°, it gives the gap fraction of a forest of Σ h² / A = D seen at zenith θ, by the
//!   Boolean (Poisson) model: T(θ) = exp(-D · a(θ) / cos θ) (Bruneton & Neyret 2012, sec. 4;
//!   Nilson 1971).
//! - The crowns' mean albedo and mean sky visibility δ (the paper's Ao), over covered texels.
//!
//! The statistics come from the same views the impostors reconstruct, so near and far read
//! the same trees.

use super::mesh_views::{MeshRaster, ViewSums};
use super::{BakeSettings, LightFieldBake, ViewLayout};
use crate::forest::model::TreeModel;
use half::f16;

/// Zenith bins: 0°, 10°, …, 90°.
pub const ZENITH_BINS: usize = 10;

/// The far-field statistics of one species.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarField {
    /// Silhouette area of a tree of height 1 seen from zenith angle 10°·k (k = 0..10), in
    /// squared tree heights.
    pub area_by_zenith: [f32; ZENITH_BINS],
    /// Mean linear albedo of the crowns' visible texels.
    pub albedo: [f32; 3],
    /// Mean sky visibility δ of those texels.
    pub occlusion: f32,
    /// Bounding sphere radius, in tree heights (the light's longest path through a crown).
    pub radius: f32,
}

impl FarField {
    /// The statistics of `bake`'s level 0.
    pub fn from_bake(bake: &LightFieldBake) -> Self {
        let layout = bake.settings.layout;
        let res = bake.settings.resolution as usize;
        let texels = res * res;
        let lut: [f64; 256] = std::array::from_fn(|i| f64::from(super::textures::srgb_to_linear(i as u8)));
        let views = (0..layout.count() as usize).map(|v| {
            let (c, d) = (&bake.color[v * texels * 4..(v + 1) * texels * 4], &bake.data[v * texels * 2..(v + 1) * texels * 2]);
            // Coverage is the colour's alpha, which weighs each texel's albedo and δ.
            let mut sums = ViewSums { texels: texels as f64, ..ViewSums::default() };
            for i in 0..texels {
                let a = f64::from(c[4 * i + 3]) / 255.0;
                sums.covered += a;
                for k in 0..3 {
                    sums.albedo[k] += a * lut[c[4 * i + k] as usize];
                }
                sums.occlusion += a * f64::from(f16::from_bits(d[2 * i + 1]).to_f32());
            }
            (layout.direction(v as u32), sums)
        });
        Self::from_views(views, bake.bounds.radius)
    }

    /// The statistics of `model`'s views in `layout`, rasterised on the CPU at `resolution`
    /// (`mesh_views`): what a species drawn as geometry uses, with no light field baked. They
    /// read the same views a bake would hold, so they match its statistics but for the
    /// texture's filtering (nearest here, bilinear in the bake) and 8-bit colour.
    pub fn from_mesh(model: &TreeModel, layout: ViewLayout, resolution: u32) -> Self {
        let bounds = model.bounds();
        // The views are independent: each thread rasterises every n-th one into its own
        // raster, and the sums are taken in view order whatever the threads (the same result).
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 8) as u32;
        let mut views: Vec<_> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|first| {
                    scope.spawn(move || {
                        let mut raster = MeshRaster::new(model, resolution);
                        (first..layout.count()).step_by(threads as usize).map(|v| (v, raster.view(model, bounds, &layout.basis(v)))).collect::<Vec<_>>()
                    })
                })
                .collect();
            workers.into_iter().flat_map(|w| w.join().expect("a view raster thread panicked")).collect()
        });
        views.sort_by_key(|&(v, _)| v);
        Self::from_views(views.into_iter().map(|(v, sums)| (layout.direction(v), sums)), bounds.radius)
    }

    /// The statistics of species `name`'s `model` with no light field baked, in place of those
    /// of a bake with `settings`: `from_mesh` in the bake's views at its resolution, within the
    /// raster's bounds (at most `mesh_views::MAX_RESOLUTION` texels a side, and a coarser
    /// lattice for a mesh too large for all the views: `mesh_views::statistics_layout`).
    pub fn in_place_of_bake(name: &str, model: &TreeModel, settings: BakeSettings) -> Self {
        let start = std::time::Instant::now();
        let resolution = settings.resolution.min(super::mesh_views::MAX_RESOLUTION);
        let layout = super::mesh_views::statistics_layout(settings.layout, model.triangle_count() as u64);
        let field = Self::from_mesh(model, layout, resolution);
        tracing::info!("{name}: far-field statistics from its mesh's {} views at {resolution}² in {:.2} s", layout.count(), start.elapsed().as_secs_f64());
        field
    }

    /// The statistics of views in a sphere of `radius` (model units), each given by its
    /// direction and what it shows.
    fn from_views(views: impl Iterator<Item = (glam::DVec3, ViewSums)>, radius: f32) -> Self {
        let square = 4.0 * f64::from(radius).powi(2);
        let (mut area, mut bin_weight) = ([0.0f64; ZENITH_BINS], [0.0f64; ZENITH_BINS]);
        let (mut colour, mut occlusion, mut covered) = ([0.0f64; 3], 0.0f64, 0.0f64);
        for (direction, sums) in views {
            covered += sums.covered;
            for (c, a) in colour.iter_mut().zip(sums.albedo) {
                *c += a;
            }
            occlusion += sums.occlusion;
            // Tent weights into the two bins around the view's zenith angle.
            let zenith = direction.z.clamp(-1.0, 1.0).acos().to_degrees().min(90.0);
            let x = zenith / 10.0;
            let lo = (x.floor() as usize).min(ZENITH_BINS - 1);
            let f = x - lo as f64;
            for (bin, w) in [(lo, 1.0 - f), ((lo + 1).min(ZENITH_BINS - 1), f)] {
                area[bin] += w * sums.covered / sums.texels.max(1.0) * square;
                bin_weight[bin] += w;
            }
        }
        let area = fill_bins(area, bin_weight);
        let albedo = if covered > 0.0 { colour.map(|c| (c / covered) as f32) } else { [0.0; 3] };
        FarField {
            area_by_zenith: area.map(|a| a as f32),
            albedo,
            occlusion: if covered > 0.0 { (occlusion / covered) as f32 } else { 1.0 },
            radius,
        }
    }

    /// The least-squares quadratic in μ = cos θ through the 10° bins, a(μ) ≈ c0 + c1·μ + c2·μ²:
    /// what the shaders evaluate per pixel (a table lookup by angle costs an arc cosine and
    /// two gathers a pixel on llvmpipe; this is two multiply-adds).
    pub fn area_fit(&self) -> [f32; 3] {
        let mut m = [[0.0f64; 3]; 3];
        let mut r = [0.0f64; 3];
        for (k, &a) in self.area_by_zenith.iter().enumerate() {
            let mu = (10.0 * k as f64).to_radians().cos();
            let basis = [1.0, mu, mu * mu];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += basis[i] * basis[j];
                }
                r[i] += basis[i] * f64::from(a);
            }
        }
        solve3(m, r).map(|c| c as f32)
    }

    /// Silhouette area at zenith cosine `mu`, interpolated between the 10° bins: the sun's,
    /// found once a frame on the CPU (the shaders evaluate the view's per pixel from
    /// [`FarField::area_fit`]).
    pub fn area_at(&self, mu: f64) -> f64 {
        let x = (mu.clamp(0.0, 1.0).acos().to_degrees() / 10.0).clamp(0.0, 9.0);
        let i = (x as usize).min(ZENITH_BINS - 2);
        let f = x - i as f64;
        f64::from(self.area_by_zenith[i]) * (1.0 - f) + f64::from(self.area_by_zenith[i + 1]) * f
    }

    /// The crowns' optical depth towards a sun of zenith cosine `mu`, per tree height² of
    /// crowns per tree spacing²: a(θ) / cos θ (cos θ at least 0.05, as the shaders clamp it).
    pub fn sun_area(&self, mu: f64) -> f64 {
        self.area_at(mu) / mu.max(0.05)
    }

    /// The mean of `fields` weighted by `weights` (species sharing a coverage channel).
    pub fn mean(fields: &[(FarField, f64)]) -> FarField {
        let total: f64 = fields.iter().map(|(_, w)| w.max(0.0)).sum();
        let n = fields.len().max(1) as f64;
        let weight = |w: f64| if total > 0.0 { w.max(0.0) / total } else { 1.0 / n };
        let mut m = FarField { area_by_zenith: [0.0; ZENITH_BINS], albedo: [0.0; 3], occlusion: 0.0, radius: 0.0 };
        for (f, w) in fields {
            let w = weight(*w) as f32;
            for k in 0..ZENITH_BINS {
                m.area_by_zenith[k] += w * f.area_by_zenith[k];
            }
            for k in 0..3 {
                m.albedo[k] += w * f.albedo[k];
            }
            m.occlusion += w * f.occlusion;
            m.radius += w * f.radius;
        }
        m
    }
}

/// The solution of m·x = r (Cramer's rule; m is the normal matrix of three independent
/// functions at ten distinct points, so never singular).
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> [f64; 3] {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    std::array::from_fn(|c| {
        let mut a = m;
        for (row, v) in a.iter_mut().zip(r) {
            row[c] = v;
        }
        det(a) / d
    })
}

/// Bin means; a bin no view fell in takes its nearest filled neighbour's.
fn fill_bins(sum: [f64; ZENITH_BINS], weight: [f64; ZENITH_BINS]) -> [f64; ZENITH_BINS] {
    let filled: Vec<usize> = (0..ZENITH_BINS).filter(|&k| weight[k] > 1e-9).collect();
    std::array::from_fn(|k| {
        if weight[k] > 1e-9 {
            return sum[k] / weight[k];
        }
        filled.iter().min_by_key(|&&j| j.abs_diff(k)).map_or(0.0, |&j| sum[j] / weight[j])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::Bounds;
    use crate::lightfield::{BakeSettings, ViewLayout};
    use glam::Vec3;

    /// A bake whose every view sees a disc of `fraction` of its square, in one colour.
    fn disc_bake(side_views: bool) -> LightFieldBake {
        let settings = BakeSettings { layout: ViewLayout { n: 4 }, resolution: 32, depth_bits: 16 };
        let res = 32usize;
        let mut color = Vec::new();
        let mut data = Vec::new();
        for v in 0..settings.layout.count() {
            let z = settings.layout.direction(v).z;
            // From above a disc of radius 0.5 (of the square's half side); from the side,
            // nothing when `side_views` is off.
            let radius = if side_views || z > 0.99 { 0.5 } else { 0.0 };
            for y in 0..res {
                for x in 0..res {
                    let p = ((x as f64 + 0.5) / res as f64 * 2.0 - 1.0, (y as f64 + 0.5) / res as f64 * 2.0 - 1.0);
                    let inside = p.0 * p.0 + p.1 * p.1 <= radius * radius;
                    color.extend([188, 188, 188, if inside { 255 } else { 0 }]);
                    data.extend([f16::from_f32(0.5).to_bits(), f16::from_f32(0.6).to_bits()]);
                }
            }
        }
        LightFieldBake { settings, bounds: Bounds { center: Vec3::new(0.0, 0.0, 0.5), radius: 0.5 }, color, data }
    }

    #[test]
    fn silhouette_areas_albedo_and_occlusion_come_from_the_views() {
        let f = FarField::from_bake(&disc_bake(true));
        // A disc of radius 0.25 tree heights (half of a sphere radius 0.5): π/16 height².
        for a in f.area_by_zenith {
            assert!((f64::from(a) - std::f64::consts::PI / 16.0).abs() < 0.01, "{:?}", f.area_by_zenith);
        }
        let linear = super::super::textures::srgb_to_linear(188);
        assert!(f.albedo.iter().all(|&c| (c - linear).abs() < 1e-4), "{:?}", f.albedo);
        assert!((f.occlusion - 0.6).abs() < 1e-3 && f.radius == 0.5);
        // Only the zenith view sees the crown: the area falls off to nothing at the horizon.
        let top = FarField::from_bake(&disc_bake(false));
        assert!(top.area_by_zenith[0] > 0.05 && top.area_by_zenith[9] < 1e-6, "{:?}", top.area_by_zenith);
    }

    #[test]
    fn areas_interpolate_between_bins() {
        let f = FarField { area_by_zenith: std::array::from_fn(|k| k as f32), albedo: [0.0; 3], occlusion: 1.0, radius: 0.5 };
        assert!((f.area_at(1.0) - 0.0).abs() < 1e-9);
        assert!((f.area_at(45f64.to_radians().cos()) - 4.5).abs() < 1e-9);
        assert!((f.area_at(0.0) - 9.0).abs() < 1e-9);
        assert!((f.sun_area(60f64.to_radians().cos()) - 6.0 / 0.5).abs() < 1e-9);
    }

    #[test]
    fn the_quadratic_fit_reproduces_quadratics_in_mu() {
        let of = |f: &dyn Fn(f64) -> f64| FarField {
            area_by_zenith: std::array::from_fn(|k| f((10.0 * k as f64).to_radians().cos()) as f32),
            albedo: [0.0; 3],
            occlusion: 1.0,
            radius: 0.5,
        };
        let c = of(&|mu| 0.3 - 0.1 * mu + 0.05 * mu * mu).area_fit();
        assert!((c[0] - 0.3).abs() < 1e-5 && (c[1] + 0.1).abs() < 1e-5 && (c[2] - 0.05).abs() < 1e-5, "{c:?}");
    }

    #[test]
    fn the_mean_weights_species_by_their_trees() {
        let a = FarField { area_by_zenith: [1.0; ZENITH_BINS], albedo: [0.1; 3], occlusion: 1.0, radius: 0.5 };
        let b = FarField { area_by_zenith: [3.0; ZENITH_BINS], albedo: [0.3; 3], occlusion: 0.0, radius: 0.7 };
        let m = FarField::mean(&[(a, 1.0), (b, 3.0)]);
        assert!((m.area_by_zenith[4] - 2.5).abs() < 1e-6 && (m.albedo[0] - 0.25).abs() < 1e-6 && (m.occlusion - 0.25).abs() < 1e-6);
        assert_eq!(FarField::mean(&[(a, 0.0), (b, 0.0)]).area_by_zenith[0], 2.0);
    }
}
