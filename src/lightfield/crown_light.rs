//! How much of a crown the eye sees is lit by the sun through that crown, read from its light
//! field exactly as a distant impostor lights itself: what the canopy layer uses for the
//! crowns' own shade (the sunlit crown fraction of Bruneton & Neyret 2012, sec. 4, Kc, for one
//! crown), so that the far forest and the billboards it replaces agree by construction.
//!
//! A billboard (`fs_card_light`) shows the texels of the view nearest the eye, each at the
//! surface that view saw, and lights each through the path from where the view nearest the
//! sun first meets the tree (`view_light_path`: none where that view's coverage is under
//! 0.25). Its sun term is albedo · exp(−τ·path). Here the same texels of the same views, at
//! the mip levels distant trees read, give for each pair of eye and sun directions the
//! distribution of path lengths over the points a billboard shows (coverage at or over its
//! cut), each weighed by its albedo's luminance and by the chance that the neighbours leave it
//! in view (`DENSITY_NODES`): the canopy's mean albedo times the histogram's mean of
//! exp(−τ·path) is then the billboards' mean sun term. Histograms, not the mean itself, so
//! that τ, which a scenario author changes while sylva runs, needs no new table.
//!
//! Trees stand at every yaw, so a direction pair is given by the view's and the sun's zenith
//! cosines and the cosine of the azimuth between them, and each entry averages `YAWS` yaws.
//! The analytic crown (`analytic_sunlit`) stands in for a species with no light field.

use super::crown_points::{alpha_cut, for_each_shown, Level};
use crate::lighting::luminance;
use super::textures::{srgb_to_linear, view_levels};
use super::LightFieldBake;
use glam::DVec3;

/// Table nodes by view zenith cosine, k/(VIEW_NODES − 1).
pub const VIEW_NODES: usize = 10;
/// Table nodes by sun zenith cosine, k/(SUN_NODES − 1).
pub const SUN_NODES: usize = 10;
/// Table nodes by the azimuth Δφ between the eye and the sun: (1 − cos Δφ)/2 = k/(AZIMUTH_NODES − 1).
pub const AZIMUTH_NODES: usize = 10;
/// Table nodes by the stand's optical depth along the view through a layer of one tree
/// height, τ_v (`stand_statistics`): log2(1 + τ_v) / 5 = k/(DENSITY_NODES − 1), so τ_v =
/// 0, 1, 3, 7, 15 and 31. In a stand the eye sees a crown point Δ tree heights below the tops
/// through its neighbours with probability exp(−τ_v·Δ) (the Boolean model, as
/// `stand_statistics`), so a dense stand shows its crowns' tops, which the sun reaches
/// through less crown.
pub const DENSITY_NODES: usize = 6;
/// Path bins over the crown's diameter; bin 0 holds the texels the sun reaches unshaded.
const PATH_BINS: usize = 16;
/// Tree yaws averaged per entry.
const YAWS: usize = 8;
/// The finest level tabulated: distant billboards read level 2 or coarser (a tree under a
/// quarter of the bake's resolution in pixels); nearer levels take this one's table.
pub const FIRST_LEVEL: usize = 2;
/// Levels tabulated from `FIRST_LEVEL` (a coarser one takes the last: 4 × 4 texels of a 128
/// bake, a tree of under 4 pixels).
pub const LEVEL_NODES: usize = 4;
/// Coverage under which a sun view sees no tree (`view_light_path`).
const SUN_VIEW_CUT: f32 = 0.25;

/// One node's path histogram: weight and weighted path sum (tree heights) per bin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Histogram {
    weight: [f32; PATH_BINS + 1],
    path: [f32; PATH_BINS + 1],
}

impl Histogram {
    fn add(&mut self, other: &Histogram) {
        for b in 0..=PATH_BINS {
            self.weight[b] += other.weight[b];
            self.path[b] += other.path[b];
        }
    }

    /// The weighted mean of exp(−τ·path), each bin at its mean path; 1 for an empty one.
    fn sunlit(&self, tau: f64) -> f64 {
        let total: f64 = self.weight.iter().map(|&w| f64::from(w)).sum();
        if total <= 0.0 {
            return 1.0;
        }
        let lit: f64 = self.weight.iter().zip(self.path).filter(|(w, _)| **w > 0.0).map(|(&w, p)| f64::from(w) * (-tau * f64::from(p) / f64::from(w)).exp()).sum();
        lit / total
    }
}

/// A species' own-crown sunlit fraction by view, sun and azimuth, and the albedo and sky
/// visibility of the crown the eye sees, per mip level.
#[derive(Debug, Clone, PartialEq)]
pub struct CrownLight {
    /// Per level from `FIRST_LEVEL`: VIEW_NODES × SUN_NODES × AZIMUTH_NODES × DENSITY_NODES
    /// histograms.
    levels: Vec<Vec<Histogram>>,
    /// Per level: VIEW_NODES × DENSITY_NODES of the points billboards show, each weighed by
    /// the chance that the neighbours leave it in view: their mean linear albedo (red, green,
    /// blue) and their sky visibility δ weighed by albedo luminance as well.
    visible: Vec<Vec<[f32; 4]>>,
}

/// A unit direction of zenith cosine `mu` at azimuth `phi`.
fn direction(mu: f64, phi: f64) -> DVec3 {
    let s = (1.0 - mu * mu).max(0.0).sqrt();
    DVec3::new(s * phi.cos(), s * phi.sin(), mu)
}

/// τ_v at density node k.
pub fn density_depth(k: usize) -> f64 {
    (5.0 * node(k, DENSITY_NODES)).exp2() - 1.0
}

/// The density coordinate of τ_v, in [0, 1] (nodes at k/(DENSITY_NODES − 1)).
pub fn density_coordinate(tau_v: f64) -> f64 {
    ((1.0 + tau_v.max(0.0)).log2() / 5.0).min(1.0)
}

/// Node k of n over [0, 1].
pub fn node(k: usize, n: usize) -> f64 {
    k as f64 / (n - 1) as f64
}

impl CrownLight {
    /// The tables of `bake`, from level `FIRST_LEVEL` down to 4×4 texels a view.
    pub fn from_bake(bake: &LightFieldBake) -> Self {
        let layout = bake.settings.layout;
        let lut: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as u8));
        let radius = f64::from(bake.bounds.radius);
        let views: Vec<Vec<Level>> = (0..layout.count() as usize)
            .map(|v| view_levels(bake, v, &lut).into_iter().skip(FIRST_LEVEL).filter(|l| l.0 >= 4).map(|(side, c, d)| Level::new(side, &c, &d, &lut)).collect())
            .collect();
        let level_count = views.first().map_or(0, Vec::len);
        let nearest = |d: DVec3| layout.weights(d).nearest() as usize;
        let bases: Vec<_> = (0..layout.count()).map(|v| layout.basis(v)).collect();
        // Each entry's pairs of views (eye, sun) for its yaws; many entries share pairs, which
        // are lit once per level.
        let entries: Vec<Vec<(usize, usize)>> = (0..VIEW_NODES * SUN_NODES * AZIMUTH_NODES)
            .map(|k| {
                let (vk, sk, ak) = (k / (SUN_NODES * AZIMUTH_NODES), (k / AZIMUTH_NODES) % SUN_NODES, k % AZIMUTH_NODES);
                let azimuth = (1.0 - 2.0 * node(ak, AZIMUTH_NODES)).clamp(-1.0, 1.0).acos();
                (0..YAWS)
                    .map(|m| {
                        let yaw = std::f64::consts::TAU * (m as f64 + 0.5) / YAWS as f64;
                        (nearest(direction(node(vk, VIEW_NODES), yaw)), nearest(direction(node(sk, SUN_NODES), yaw + azimuth)))
                    })
                    .collect()
            })
            .collect();
        let mut pairs: Vec<(usize, usize)> = entries.iter().flatten().copied().collect();
        pairs.sort_unstable();
        pairs.dedup();
        // The pairs are independent: each thread lights every n-th one, at every level.
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 8);
        let lit: Vec<Vec<[Histogram; DENSITY_NODES]>> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|first| {
                    let (pairs, views, bases) = (&pairs, &views, &bases);
                    scope.spawn(move || {
                        (first..pairs.len())
                            .step_by(threads)
                            .map(|i| {
                                let (eye, sun) = pairs[i];
                                (0..level_count)
                                    .map(|level| {
                                        let mut h = [Histogram::default(); DENSITY_NODES];
                                        add_view_pair(&mut h, &views[eye][level], &views[sun][level], &bases[eye], &bases[sun], radius, alpha_cut(FIRST_LEVEL + level));
                                        h
                                    })
                                    .collect::<Vec<_>>()
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            let mut by_worker: Vec<_> = workers.into_iter().map(|w| w.join().expect("a crown light thread panicked").into_iter()).collect();
            (0..pairs.len()).map(|i| by_worker[i % threads].next().expect("every pair lit")).collect()
        });
        let levels = (0..level_count)
            .map(|level| {
                entries
                    .iter()
                    .flat_map(|yaws| {
                        let mut sum = [Histogram::default(); DENSITY_NODES];
                        for pair in yaws {
                            let i = pairs.binary_search(pair).expect("every pair listed");
                            for (s, h) in sum.iter_mut().zip(&lit[i][level]) {
                                s.add(h);
                            }
                        }
                        sum
                    })
                    .collect()
            })
            .collect();
        let visible = (0..level_count)
            .map(|level| {
                (0..VIEW_NODES)
                    .flat_map(|vk| {
                        let mut sums = [[0.0f64; 6]; DENSITY_NODES];
                        for m in 0..YAWS {
                            let yaw = std::f64::consts::TAU * (m as f64 + 0.5) / YAWS as f64;
                            let eye = nearest(direction(node(vk, VIEW_NODES), yaw));
                            add_visible(&mut sums, &views[eye][level], &bases[eye], radius, alpha_cut(FIRST_LEVEL + level));
                        }
                        sums.map(|[r, g, b, w, lum_occlusion, lum]| if w > 0.0 && lum > 0.0 { [(r / w) as f32, (g / w) as f32, (b / w) as f32, (lum_occlusion / lum) as f32] } else { [0.0; 4] })
                    })
                    .collect()
            })
            .collect();
        CrownLight { levels, visible }
    }

    /// Memory of the tables, bytes.
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.len() * std::mem::size_of::<Histogram>()).sum::<usize>() + self.visible.iter().map(|a| a.len() * 16).sum::<usize>()
    }

    /// The crown points a view of zenith cosine `view_mu` sees at mip level `level`
    /// (fractional: the levels blend) in a stand of view optical depth `tau_v`, each weighed
    /// by the chance that the neighbours leave it in view: their mean linear albedo (red,
    /// green, blue) and their sky visibility δ weighed by albedo luminance (so that albedo ·
    /// δ has the points' mean luminance). A dense stand shows its crowns' outer foliage,
    /// not the bark and inner branches that the mean over whole views (`far_field`) holds.
    /// Linear between nodes.
    pub fn visible_crown(&self, view_mu: f64, level: f64, tau_v: f64) -> [f64; 4] {
        let Some(last) = self.visible.len().checked_sub(1) else { return [0.0; 4] };
        let x = (level - FIRST_LEVEL as f64).clamp(0.0, last as f64);
        let l0 = (x.floor() as usize).min(last);
        let fl = x - l0 as f64;
        let mut sum = [0.0; 4];
        for (l, wl) in [(l0, 1.0 - fl), ((l0 + 1).min(last), fl)] {
            for (vk, wv) in corners(view_mu, VIEW_NODES) {
                for (dk, wd) in corners(density_coordinate(tau_v), DENSITY_NODES) {
                    let a = self.visible[l][vk * DENSITY_NODES + dk];
                    (0..4).for_each(|c| sum[c] += wl * wv * wd * f64::from(a[c]));
                }
            }
        }
        sum
    }

    /// The sunlit fraction of the crown a view of zenith cosine `view_mu` sees, under a sun of
    /// zenith cosine `sun_mu` at azimuth cosine `cos_azimuth` from it, with extinction `tau`
    /// per tree height, at mip level `level` (fractional: the levels blend, as the sampler's
    /// do), in a stand of view optical depth `tau_v` (0: a tree alone). Linear between nodes.
    pub fn sunlit(&self, view_mu: f64, sun_mu: f64, cos_azimuth: f64, tau: f64, level: f64, tau_v: f64) -> f64 {
        let Some(last) = self.levels.len().checked_sub(1) else { return 1.0 };
        let x = (level - FIRST_LEVEL as f64).clamp(0.0, last as f64);
        let l0 = (x.floor() as usize).min(last);
        let fl = x - l0 as f64;
        let at = |l: usize| {
            let mut sum = 0.0;
            for (sk, ws) in corners(sun_mu, SUN_NODES) {
                for (ak, wa) in corners(0.5 * (1.0 - cos_azimuth), AZIMUTH_NODES) {
                    for (vk, wv) in corners(view_mu, VIEW_NODES) {
                        for (dk, wd) in corners(density_coordinate(tau_v), DENSITY_NODES) {
                            // A query on a node (as the per-frame table's are) skips the
                            // corners it gives no weight.
                            if ws * wa * wv * wd > 0.0 {
                                sum += ws * wa * wv * wd * self.levels[l][((vk * SUN_NODES + sk) * AZIMUTH_NODES + ak) * DENSITY_NODES + dk].sunlit(tau);
                            }
                        }
                    }
                }
            }
            sum
        };
        if fl > 0.0 { (1.0 - fl) * at(l0) + fl * at((l0 + 1).min(last)) } else { at(l0) }
    }
}

/// The two nodes of n over [0, 1] around x (clamped to [0, 1]), with their linear weights.
pub fn corners(x: f64, n: usize) -> [(usize, f64); 2] {
    let t = x.clamp(0.0, 1.0) * (n - 1) as f64;
    let k = (t.floor() as usize).min(n - 2);
    let f = t - k as f64;
    [(k, 1.0 - f), (k + 1, f)]
}

/// Per density node, how likely the neighbours leave a crown point at `point` (in the view
/// sphere of `radius` tree heights) in view: exp(−τ_v·Δ), Δ its depth below the sphere's top
/// in tree heights (a constant offset to the crown's own top scales every weight alike). At
/// τ_v = 2^k − 1 each node's is the one before squared, times e^−Δ.
fn seen_by_density(point: DVec3, radius: f64) -> [f32; DENSITY_NODES] {
    let step = (-(1.0 - point.z) * radius).exp() as f32;
    let mut seen = 1.0f32;
    std::array::from_fn(|_| {
        let s = seen;
        seen = seen * seen * step;
        s
    })
}

/// Adds to `h`, per density node, the points of the eye's view a billboard shows (filtered
/// coverage at or over `cut`, in their straight colour: `fs_card_depth`, `fs_card_light`),
/// lit along the sun's view: at the surface the eye view saw there (`surface_offset`), behind
/// where the sun view first meets the tree (`view_light_path`), in tree heights (the sphere's
/// `radius` per local unit), each weighed by its albedo's luminance and by how likely the
/// neighbours leave it in view.
fn add_view_pair(h: &mut [Histogram; DENSITY_NODES], eye: &Level, sun: &Level, eye_basis: &super::views::ViewBasis, sun_basis: &super::views::ViewBasis, radius: f64, cut: f32) {
    let bin_width = 2.0 * radius / PATH_BINS as f64;
    for_each_shown(eye, eye_basis, cut, |shown| {
        let p = shown.point;
        let s = sun.bilinear(p.dot(sun_basis.right) * 0.5 + 0.5, 0.5 - p.dot(sun_basis.up) * 0.5);
        let path = if s.coverage < SUN_VIEW_CUT { 0.0 } else { (1.0 - 2.0 * f64::from(s.depth / s.coverage.max(1e-4)) - p.dot(sun_basis.back)).max(0.0) * radius };
        let bin = if path <= 0.0 { 0 } else { 1 + ((path / bin_width) as usize).min(PATH_BINS - 1) };
        let weight = luminance(shown.albedo.map(f64::from)) as f32;
        for (h, seen) in h.iter_mut().zip(seen_by_density(p, radius)) {
            h.weight[bin] += weight * seen;
            h.path[bin] += weight * seen * path as f32;
        }
    });
}

/// Adds to `sums`, per density node, over the points of the eye's view a billboard shows,
/// each weighed by how likely the neighbours leave it in view: albedo (red, green, blue), the
/// weight, δ times the albedo's luminance and that luminance.
fn add_visible(sums: &mut [[f64; 6]; DENSITY_NODES], eye: &Level, basis: &super::views::ViewBasis, radius: f64, cut: f32) {
    for_each_shown(eye, basis, cut, |shown| {
        let lum = luminance(shown.albedo.map(f64::from));
        for (sum, seen) in sums.iter_mut().zip(seen_by_density(shown.point, radius)) {
            let seen = f64::from(seen);
            (0..3).for_each(|c| sum[c] += seen * f64::from(shown.albedo[c]));
            sum[3] += seen;
            sum[4] += seen * lum * f64::from(shown.occlusion);
            sum[5] += seen * lum;
        }
    });
}

/// The crown's sunlit fraction with no light field to read: the (1 + v·l)/2 of the visible
/// side that faces the sun is lit, the rest through the crown's diameter (2 × `radius`, tree
/// heights).
pub fn analytic_sunlit(view_mu: f64, sun_mu: f64, cos_azimuth: f64, tau: f64, radius: f64) -> f64 {
    let v_dot_l = view_mu * sun_mu + (1.0 - view_mu * view_mu).max(0.0).sqrt() * (1.0 - sun_mu * sun_mu).max(0.0).sqrt() * cos_azimuth;
    let facing = 0.5 * (1.0 + v_dot_l.clamp(-1.0, 1.0));
    facing + (1.0 - facing) * (-tau * 2.0 * radius).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::Bounds;
    use crate::lightfield::{BakeSettings, ViewLayout};
    use glam::Vec3;
    use half::f16;

    /// A bake of a sphere of radius `radius` tree heights: every view sees a disc filling its
    /// square, its depth the sphere's near surface, in one colour.
    fn sphere_bake(radius: f32) -> LightFieldBake {
        let settings = BakeSettings { layout: ViewLayout { n: 9 }, resolution: 128, depth_bits: 16 };
        let res = settings.resolution as usize;
        let mut view_color = Vec::new();
        let mut view_data = Vec::new();
        for y in 0..res {
            for x in 0..res {
                let p = ((x as f64 + 0.5) / res as f64 * 2.0 - 1.0, 1.0 - (y as f64 + 0.5) / res as f64 * 2.0);
                let rho2 = p.0 * p.0 + p.1 * p.1;
                let inside = rho2 <= 1.0;
                // The surface at z = √(1 − ρ²) towards the camera: depth (1 − z) / 2.
                let depth = if inside { (1.0 - (1.0 - rho2).sqrt()) / 2.0 } else { 1.0 };
                view_color.extend([120, 150, 90, if inside { 255 } else { 0 }]);
                view_data.extend([f16::from_f64(depth).to_bits(), f16::from_f32(0.6).to_bits()]);
            }
        }
        let views = settings.layout.count() as usize;
        LightFieldBake {
            settings,
            bounds: Bounds { center: Vec3::new(0.0, 0.0, 0.5), radius },
            color: view_color.repeat(views),
            data: view_data.repeat(views),
        }
    }

    /// A sphere lit from behind, eye and sun on the horizon on opposite sides: each point of
    /// the disc the eye sees lies 2√(1 − ρ²) radii behind where the sun enters, so the mean
    /// of exp(−τ·path) over the disc is ∫₀¹ 2s·exp(−2ks) ds = (1 − e^{−2k}(1 + 2k)) / (2k²),
    /// k = τ·r. Lit from the eye's side, no path at all: 1.
    #[test]
    fn a_sphere_reads_its_known_sunlit_fractions() {
        let r = 0.2;
        let light = CrownLight::from_bake(&sphere_bake(r));
        for tau in [1.0, 3.0, 10.0] {
            let k = tau * f64::from(r);
            let expected = (1.0 - (-2.0 * k).exp() * (1.0 + 2.0 * k)) / (2.0 * k * k);
            let got = light.sunlit(0.0, 0.0, -1.0, tau, 2.0, 0.0);
            // Level 2 is 32 texels across, sampled 32 across: the larger k, the more the mean
            // rests on the disc's last samples at the rim, whose filtered depth is blurred
            // inwards (measured +0.4, +1.2 and +3.8 % at k = 0.2, 0.6 and 2).
            assert!((got / expected - 1.0).abs() < 0.005 + 0.02 * k, "τ {tau}: {got} against {expected}");
            assert!((light.sunlit(0.0, 0.0, 1.0, tau, 2.0, 0.0) - 1.0).abs() < 0.02, "front-lit: {}", light.sunlit(0.0, 0.0, 1.0, tau, 2.0, 0.0));
        }
        // Back-lit reads darker than side-lit, side-lit than front-lit; more τ, darker still.
        let (back, side, front) = (light.sunlit(0.3, 0.5, -1.0, 10.0, 3.0, 0.0), light.sunlit(0.3, 0.5, 0.0, 10.0, 3.0, 0.0), light.sunlit(0.3, 0.5, 1.0, 10.0, 3.0, 0.0));
        assert!(back < side && side < front, "{back} {side} {front}");
        assert!(light.sunlit(0.3, 0.5, -1.0, 20.0, 3.0, 0.0) < back);
    }

    /// Under a high sun a sphere's top is lit through less crown than its flanks, so a stand
    /// dense enough to hide the flanks shows a sunlit fraction that rises with its optical
    /// depth; a tree alone reads the same at every level's table as the known answer above.
    #[test]
    fn a_denser_stand_shows_the_crowns_sunlit_tops() {
        let light = CrownLight::from_bake(&sphere_bake(0.4));
        let lit = |tau_v| light.sunlit(0.2, 0.9, -1.0, 10.0, 3.0, tau_v);
        let (alone, some, dense) = (lit(0.0), lit(3.0), lit(31.0));
        assert!(alone < some && some < dense, "{alone} {some} {dense}");
        // Between density nodes the table is linear in log2(1 + τ_v).
        let (a, b, mid) = (lit(1.0), lit(3.0), lit(2f64.powf(1.5) - 1.0));
        assert!((mid - 0.5 * (a + b)).abs() < 1e-9, "{a} {b} {mid}");
    }

    /// A sphere of one colour and one δ shows that colour and that δ from every view, at
    /// every level and density: the weights change which points count, not their mean.
    #[test]
    fn a_sphere_of_one_colour_is_seen_in_that_colour() {
        let light = CrownLight::from_bake(&sphere_bake(0.4));
        let linear = [120u8, 150, 90].map(|c| f64::from(srgb_to_linear(c)));
        for (mu, level, tau_v) in [(0.0, 2.0, 0.0), (0.5, 3.5, 7.0), (1.0, 5.0, 31.0)] {
            let seen = light.visible_crown(mu, level, tau_v);
            for c in 0..3 {
                assert!((seen[c] / linear[c] - 1.0).abs() < 0.01, "{mu} {level} {tau_v}: {seen:?} against {linear:?}");
            }
            assert!((seen[3] - 0.6).abs() < 0.01, "δ {}", seen[3]);
        }
    }

    #[test]
    fn the_analytic_crown_is_lit_on_its_sunward_half() {
        assert!((analytic_sunlit(1.0, 1.0, 1.0, 10.0, 0.5) - 1.0).abs() < 1e-12);
        assert!((analytic_sunlit(0.0, 0.0, -1.0, 10.0, 0.5) - (-10.0f64).exp()).abs() < 1e-12);
        assert!((analytic_sunlit(0.0, 0.0, 0.0, 0.0, 0.5) - 1.0).abs() < 1e-12);
    }
}
