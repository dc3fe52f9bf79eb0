//! Sun and sky light reaching the ground, on the CPU.
//!
//! A clear-sky model small enough to evaluate once per frame: the sun's irradiance is the solar
//! constant attenuated by the atmosphere along the sun's air mass (Kasten & Young 1989), and the
//! sky's irradiance and colours follow the sun's elevation through twilight. Units are
//! relative (the sun above the atmosphere is 1 per channel). The shaders receive these values
//! as uniforms and apply the same terrain shading as [`shade_terrain`], which tests use as the
//! known answer for GPU renders.

use crate::sun::SunPosition;
use glam::Vec3;

/// Zenith optical depth per channel (R, G, B): Rayleigh scattering, strongest in blue, plus
/// a little aerosol. It makes the low sun orange and the sky blue.
pub const ZENITH_OPTICAL_DEPTH: Vec3 = Vec3::new(0.14, 0.23, 0.42);
/// Exposure applied before tone mapping, times the scenario's exposure.
pub const BASE_EXPOSURE: f32 = 10.0;

/// The light of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector towards the sun (x east, y north, z up).
    pub sun_dir: Vec3,
    /// Irradiance of the sun on a surface facing it, after the atmosphere.
    pub sun_irradiance: Vec3,
    /// Irradiance of the whole sky on a horizontal surface.
    pub sky_irradiance: Vec3,
    /// Sky radiance straight up.
    pub sky_zenith: Vec3,
    /// Sky radiance at the horizon; also the colour of distant haze.
    pub sky_horizon: Vec3,
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Relative optical air mass at an elevation in degrees (Kasten & Young 1989). Finite at and
/// below the horizon, where it is held at its horizon value (≈ 38).
pub fn air_mass(elevation_deg: f64) -> f64 {
    let e = elevation_deg.max(0.0);
    1.0 / (e.to_radians().sin() + 0.50572 * (e + 6.07995).powf(-1.6364))
}

/// The light for a sun position.
pub fn lighting(sun: &SunPosition) -> Lighting {
    let e = sun.elevation_deg;
    // The disc sets over about a degree around the apparent horizon.
    let above = smoothstep(-1.0, 0.5, e) as f32;
    let transmittance = (-ZENITH_OPTICAL_DEPTH * air_mass(e) as f32).exp();
    let sun_irradiance = transmittance * above;
    // Daylight grows like √sin(e) and fades through civil twilight (down to −6°, then night).
    let day = (smoothstep(-7.0, 0.0, e) * (0.08 + 0.92 * e.max(0.0).to_radians().sin().sqrt())) as f32;
    let low_sun = (1.0 - smoothstep(0.0, 20.0, e)) as f32;
    let night = Vec3::new(0.002, 0.003, 0.006);
    let sky_irradiance = Vec3::new(0.13, 0.17, 0.26) * day + night;
    // Radiances: a uniform sky of radiance L gives irradiance πL; the horizon is brighter
    // than the zenith, and warm when the sun is low.
    let sky_zenith = Vec3::new(0.022, 0.042, 0.095) * day + night;
    let horizon_tint = Vec3::new(0.070, 0.077, 0.090).lerp(Vec3::new(0.085, 0.060, 0.045), low_sun);
    let sky_horizon = horizon_tint * day + night;
    Lighting {
        sun_dir: sun.direction().as_vec3(),
        sun_irradiance,
        sky_irradiance,
        sky_zenith,
        sky_horizon,
    }
}

/// Ground colour by relative altitude (0 at the scenario's minimum height, 1 at its maximum)
/// and slope: meadow in the valleys, forest on the hillsides, dry rock on high ground and on
/// slopes steeper than about 35°. Keep in sync with `terrain_albedo` in terrain.wgsl.
pub fn terrain_albedo(altitude: f32, slope_cos: f32) -> Vec3 {
    let meadow = Vec3::new(0.11, 0.15, 0.06);
    let forest = Vec3::new(0.055, 0.085, 0.04);
    let high = Vec3::new(0.16, 0.15, 0.11);
    let rock = Vec3::new(0.20, 0.19, 0.17);
    let a = altitude.clamp(0.0, 1.0);
    let by_altitude = if a < 0.4 {
        meadow.lerp(forest, a / 0.4)
    } else {
        forest.lerp(high, (a - 0.4) / 0.6)
    };
    // slope_cos = n·z: 0.82 ≈ 35°, 0.64 ≈ 50°.
    let t = ((0.82 - slope_cos) / (0.82 - 0.64)).clamp(0.0, 1.0);
    by_altitude.lerp(rock, t * t * (3.0 - 2.0 * t))
}

/// Radiance leaving Lambertian ground of albedo `albedo` and normal `n` (albedo · E / π):
/// the sun by n·l, and the sky seen by a tilted surface, (1 + n·z)/2 of the horizontal sky
/// irradiance.
pub fn shade_terrain(light: &Lighting, n: Vec3, albedo: Vec3) -> Vec3 {
    let sun = light.sun_irradiance * n.dot(light.sun_dir).max(0.0);
    let sky = light.sky_irradiance * (0.5 * (1.0 + n.z));
    albedo * (sun + sky) / std::f32::consts::PI
}

/// The sky's radiance at elevation sine `up` ≥ 0, without the sun. Same as `sky_radiance` in
/// frame.inc.wgsl.
pub fn sky_radiance(light: &Lighting, up: f32) -> Vec3 {
    light.sky_horizon.lerp(light.sky_zenith, up.max(0.0).powf(0.45))
}

/// Water's diffuse albedo under its surface: deep, clear water returns little.
pub const WATER_ALBEDO: Vec3 = Vec3::new(0.010, 0.022, 0.030);
/// Cox & Munk's (1954) mean square slope of the sea for a 3 m/s wind: 0.003 + 0.00512·3.
pub const WATER_SLOPE_VARIANCE: f32 = 0.01836;

/// Schlick's approximation of water's Fresnel reflectance (0.02 at normal incidence).
pub fn water_fresnel(cos_theta: f32) -> f32 {
    let m = 1.0 - cos_theta.clamp(0.0, 1.0);
    0.02 + 0.98 * m.powi(5)
}

/// Radiance leaving flat water towards the eye (unit `to_eye`, pointing up and away from the
/// water), with the sun's visibility `sun_visible`: the sky mirrored by Fresnel, the sun's
/// glitter after Cox & Munk, E·F·p(slope) / (4·cos θv·cos⁴ β), and the water body's diffuse
/// light. Same as `shade_water` in terrain.wgsl.
pub fn shade_water(light: &Lighting, to_eye: Vec3, sun_visible: f32) -> Vec3 {
    let l = light.sun_dir;
    let mu_v = to_eye.z.max(1e-3);
    let reflected = sky_radiance(light, mu_v) * water_fresnel(mu_v);
    let h = (to_eye + l).normalize();
    let cos2 = h.z.max(1e-3).powi(2);
    let slopes = (-(1.0 - cos2) / (cos2 * WATER_SLOPE_VARIANCE)).exp() / (std::f32::consts::PI * WATER_SLOPE_VARIANCE * cos2 * cos2);
    let glitter = light.sun_irradiance * (water_fresnel(to_eye.dot(h)) * slopes * sun_visible / (4.0 * mu_v));
    let body = WATER_ALBEDO * (1.0 - water_fresnel(mu_v)) * (light.sun_irradiance * (l.z.max(0.0) * sun_visible) + light.sky_irradiance) / std::f32::consts::PI;
    reflected + glitter + body
}

/// The haze's transmittance along a view ray from an eye at height `eye_z` to a point
/// `rel_z` metres above it and `distance` metres away. At `base_m` the extinction is
/// Koschmieder's 3.912 / `visibility_m` (contrast falls to 2 % at the visibility distance);
/// it falls as exp(−(z − base) / H) with height z, H = `haze_height_m`, so the ray's optical
/// depth is the extinction at its two ends' mean density over the segment,
/// (e^−b − e^−a) / (a − b) with a, b the ends' heights over the base in H.
/// Keep in sync with `haze_transmittance` in shaders/frame.inc.wgsl.
pub fn haze_transmittance(visibility_m: f64, haze_height_m: f64, base_m: f64, eye_z: f64, rel_z: f64, distance: f64) -> f64 {
    // The ends' heights over the base in scale heights, no lower than 20 below it, where the
    // density would overflow.
    let a = ((eye_z - base_m) / haze_height_m).max(-20.0);
    let b = ((eye_z + rel_z - base_m) / haze_height_m).max(-20.0);
    let mean = if (a - b).abs() < 1e-3 { (-0.5 * (a + b)).exp() } else { ((-b).exp() - (-a).exp()) / (a - b) };
    (-distance * 3.912 / visibility_m * mean).exp()
}

/// Haze of transmittance `t` (`haze_transmittance`) over `radiance`, towards the horizon's
/// colour.
pub fn apply_haze(light: &Lighting, radiance: Vec3, t: f64) -> Vec3 {
    let t = t as f32;
    radiance * t + light.sky_horizon * (1.0 - t)
}

/// Rec. 709 luminance of a linear colour.
pub fn luminance(rgb: [f64; 3]) -> f64 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// Tone mapping to display-linear [0, 1): 1 − exp(−exposure · x).
pub fn tonemap(radiance: Vec3, exposure: f32) -> Vec3 {
    Vec3::ONE - (-radiance * exposure).exp()
}

/// Parameters of the trees' Bruneton–Neyret lighting (Fang et al. eq. 10–12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeLightParams {
    /// Extinction through the crown per unit of tree height (the paper's τ = 10).
    pub tau: f64,
    /// Hot spot strength a1 (eq. 11).
    pub hot_spot_a1: f64,
    /// Hot spot sharpness a2 (eq. 11), per radian.
    pub hot_spot_a2: f64,
}

/// The hot spot f(v, l) = 1 − a1·(1 − exp(−a2·acos(v·l))) (eq. 11): 1 with the sun straight
/// behind the eye (v = l), dimmer away from it. The dot product is clamped first: rounding
/// can push it a hair above 1, where acos has no value.
pub fn hot_spot(v_dot_l: f64, a1: f64, a2: f64) -> f64 {
    1.0 - a1 * (1.0 - (-a2 * v_dot_l.clamp(-1.0, 1.0).acos()).exp())
}

/// Transmittance of sunlight through `path` (in tree heights) of crown: exp(−τ·path).
pub fn crown_transmittance(tau: f64, path: f64) -> f64 {
    (-tau.max(0.0) * path.max(0.0)).exp()
}

/// Sky occlusion by the neighbours: a point `depth_m` below the canopy top in a forest whose
/// trees stand `spacing_m` apart sees the sky through a hole of that radius: 1/(1 + d²/r²)
/// (eq. 12). A negative spacing means no neighbours (a tree standing alone).
pub fn neighbour_occlusion(depth_m: f64, spacing_m: f64) -> f64 {
    if spacing_m < 0.0 {
        return 1.0;
    }
    1.0 / (1.0 + depth_m.max(0.0).powi(2) / spacing_m.powi(2).max(1e-12))
}

/// The share of the sky a forest floor sees through a Boolean stand of crowns of vertical
/// optical depth `x` (λ·a): the cosine-weighted mean of the gap fraction exp(−x / cos θ) over
/// the hemisphere, 2·E₃(x) (Nilson 1971), as the rational exp(−x)·(1 + p·x) / (1 + (p + 1)·x +
/// (p / 2)·x²), p = 1.57, which is exact at x = 0 with its slope there (−2) and follows its
/// tail 2·exp(−x) / x. Keep in sync with `floor_sky_share` in shaders/terrain.wgsl.
pub fn floor_sky_share(x: f64) -> f64 {
    let x = x.max(0.0);
    (-x).exp() * (1.0 + 1.57 * x) / (1.0 + 2.57 * x + 0.785 * x * x)
}

/// Sky occlusion by the slope: (1 + n·z)/2 of the sky over ground of normal n (eq. 12).
pub fn slope_occlusion(normal_z: f64) -> f64 {
    0.5 * (1.0 + normal_z.clamp(-1.0, 1.0))
}

/// Radiance of a tree point of albedo `albedo` (eq. 10 and 12, V(P_l) = 1): the sun through
/// `path` tree heights of crown with the hot spot, plus the sky through the self-occlusion δ,
/// the neighbours and the slope. The phase function is taken isotropic and normalised so that
/// an unshadowed point reflects the sun like a Lambertian surface facing it.
/// Keep in sync with `forest_radiance` in shaders/frame.inc.wgsl.
#[allow(clippy::too_many_arguments)]
pub fn tree_radiance(light: &Lighting, p: &TreeLightParams, albedo: Vec3, self_occlusion: f64, path: f64, v_dot_l: f64, ground_normal_z: f64, depth_m: f64, spacing_m: f64) -> Vec3 {
    let sun = light.sun_irradiance * (crown_transmittance(p.tau, path) * hot_spot(v_dot_l, p.hot_spot_a1, p.hot_spot_a2)) as f32;
    let sky_factor = self_occlusion * neighbour_occlusion(depth_m, spacing_m) * slope_occlusion(ground_normal_z);
    albedo * (sun + light.sky_irradiance * sky_factor as f32) / std::f32::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(elevation_deg: f64) -> Lighting {
        lighting(&SunPosition { azimuth_deg: 180.0, elevation_deg })
    }

    /// 2·E₃(x) = ∫₀¹ 2μ·exp(−x/μ) dμ, by the midpoint rule on 20,000 steps.
    fn hemisphere_gap_fraction(x: f64) -> f64 {
        let n = 20_000;
        (0..n).map(|i| (i as f64 + 0.5) / n as f64).map(|mu| 2.0 * mu * (-x / mu).exp()).sum::<f64>() / n as f64
    }

    #[test]
    fn a_forest_floor_sees_the_sky_through_the_gaps_of_the_whole_hemisphere() {
        // Known values of 2·E₃ (Abramowitz & Stegun, table 5.4: E₃(1) = 0.109692, E₃(0.5) =
        // 0.221604), then against the integral from a sparse stand to a closed one.
        assert!((hemisphere_gap_fraction(1.0) - 2.0 * 0.109692).abs() < 1e-5);
        assert!((hemisphere_gap_fraction(0.5) - 2.0 * 0.221604).abs() < 1e-5);
        assert_eq!(floor_sky_share(0.0), 1.0);
        for k in 0..=60 {
            let x = 0.1 * f64::from(k);
            let exact = hemisphere_gap_fraction(x);
            let share = floor_sky_share(x);
            assert!((share / exact - 1.0).abs() < 0.016, "x = {x}: {share} against 2·E3 = {exact}");
        }
        // The gap fraction at 60° alone, exp(−2x), which it replaces, reads under it: 10.6 %
        // where the floor sees half the sky, 30 % where it sees a fifth.
        assert!((1.0 - (-0.7f64).exp() / hemisphere_gap_fraction(0.35) - 0.106).abs() < 0.002);
        assert!((1.0 - (-1.6f64).exp() / hemisphere_gap_fraction(0.8) - 0.300).abs() < 0.002);
        // Past a closed stand it falls away smoothly, never below zero.
        assert!(floor_sky_share(40.0) > 0.0 && floor_sky_share(40.0) < 1e-17);
        // The shader evaluates the same rational.
        let shader = include_str!("../shaders/terrain.wgsl");
        assert!(shader.contains("return exp(-x) * (1.0 + 1.57 * x) / (1.0 + 2.57 * x + 0.785 * x * x);"), "terrain.wgsl's floor_sky_share is not lighting::floor_sky_share");
    }

    #[test]
    fn zenith_sun_is_attenuated_by_one_air_mass() {
        let l = at(90.0);
        assert!((air_mass(90.0) - 1.0).abs() < 1e-3);
        let want = (-ZENITH_OPTICAL_DEPTH).exp();
        assert!((l.sun_irradiance - want).abs().max_element() < 2e-3, "{}", l.sun_irradiance);
    }

    #[test]
    fn low_sun_is_redder_and_dimmer() {
        let (high, low) = (at(60.0), at(3.0));
        assert!(low.sun_irradiance.length() < high.sun_irradiance.length());
        let ratio = |v: Vec3| v.x / v.z;
        assert!(ratio(low.sun_irradiance) > ratio(high.sun_irradiance) * 2.0);
    }

    #[test]
    fn below_the_horizon_there_is_no_sun_and_everything_is_finite() {
        for e in [-90.0, -18.0, -6.0, -1.0, -0.833, 0.0, 1e-12, 89.9999, 90.0] {
            let l = at(e);
            for v in [l.sun_irradiance, l.sky_irradiance, l.sky_zenith, l.sky_horizon] {
                assert!(v.is_finite() && v.min_element() >= 0.0, "elevation {e}: {v}");
            }
        }
        assert_eq!(at(-2.0).sun_irradiance, Vec3::ZERO);
        assert!(at(-3.0).sky_irradiance.length() > at(-10.0).sky_irradiance.length());
    }

    #[test]
    fn flat_ground_under_a_known_sun_gets_the_known_radiance() {
        // Sun at 30°: n·l = sin 30° = 0.5; a flat surface sees the whole sky.
        let l = at(30.0);
        let albedo = Vec3::splat(0.2);
        let got = shade_terrain(&l, Vec3::Z, albedo);
        let want = albedo * (l.sun_irradiance * 0.5 + l.sky_irradiance) / std::f32::consts::PI;
        assert!((got - want).abs().max_element() < 1e-6);
    }

    #[test]
    fn a_vertical_wall_sees_half_the_sky_and_no_sun_from_behind() {
        let l = at(20.0); // sun due south: direction has y < 0
        let facing_north = shade_terrain(&l, Vec3::Y, Vec3::ONE);
        let want = l.sky_irradiance * 0.5 / std::f32::consts::PI;
        assert!((facing_north - want).abs().max_element() < 1e-6);
    }

    #[test]
    fn haze_tends_to_the_horizon_colour() {
        let l = at(40.0);
        assert_eq!(apply_haze(&l, Vec3::ONE, haze_transmittance(1000.0, 1500.0, 0.0, 0.0, 0.0, 0.0)), Vec3::ONE);
        let far = apply_haze(&l, Vec3::ONE, haze_transmittance(1000.0, 1500.0, 0.0, 0.0, 0.0, 1.0e6));
        assert!((far - l.sky_horizon).abs().max_element() < 1e-6);
    }

    #[test]
    fn haze_thins_with_height_as_its_density_integrates() {
        // Along the ground at the base: Koschmieder's 2 % at the visibility.
        assert!((haze_transmittance(10_000.0, 1_500.0, 200.0, 200.0, 0.0, 10_000.0) - 0.02).abs() < 1e-4);
        // Level at one scale height up: e times thinner.
        let level = haze_transmittance(10_000.0, 1_500.0, 200.0, 1_700.0, 0.0, 10_000.0);
        assert!((level.ln() + 3.912 / std::f64::consts::E).abs() < 1e-3, "{level}");
        // Straight down from 3 km to the base: the integral of the density, H·(1 − e^−2), over
        // the path, by a numerical sum.
        let steps = 10_000;
        let sum: f64 = (0..steps).map(|i| (-(f64::from(i) + 0.5) / f64::from(steps) * 2.0).exp()).sum::<f64>() / f64::from(steps);
        let down = haze_transmittance(10_000.0, 1_500.0, 0.0, 3_000.0, -3_000.0, 3_000.0);
        assert!((down.ln() + 3.912 * 0.3 * sum).abs() < 1e-6, "{down}");
        assert!((sum - (1.0 - (-2.0f64).exp()) / 2.0).abs() < 1e-6);
        // Up and down the same segment alike; a large scale height is the uniform haze.
        let up = haze_transmittance(10_000.0, 1_500.0, 0.0, 0.0, 3_000.0, 3_000.0);
        assert!((up - down).abs() < 1e-12);
        let uniform = haze_transmittance(10_000.0, 1.0e9, 0.0, 3_000.0, -3_000.0, 3_000.0);
        assert!((uniform - (-3.912 * 0.3f64).exp()).abs() < 1e-6);
        // Far from the base, no overflow: 100 km up looking down, and 40 km below it.
        assert!(haze_transmittance(10_000.0, 1_500.0, 0.0, 100_000.0, -100_000.0, 100_000.0).is_finite());
        assert!(haze_transmittance(10_000.0, 1_500.0, 0.0, -40_000.0, 0.0, 1_000.0).is_finite());
    }

    #[test]
    fn steep_slopes_are_rock() {
        let rock = terrain_albedo(0.2, 0.3);
        assert!((rock - Vec3::new(0.20, 0.19, 0.17)).abs().max_element() < 1e-6);
        assert!(terrain_albedo(f32::NAN.max(0.0), 1.0).is_finite());
    }

    const PAPER: TreeLightParams = TreeLightParams { tau: 10.0, hot_spot_a1: 0.5, hot_spot_a2: 4.0 };

    #[test]
    fn no_extinction_without_crown_or_with_tau_zero() {
        assert_eq!(crown_transmittance(0.0, 0.7), 1.0);
        assert_eq!(crown_transmittance(10.0, 0.0), 1.0);
        assert!((crown_transmittance(10.0, 0.1) - (-1.0f64).exp()).abs() < 1e-12);
        for tau in [0.0, 1e-9, 10.0, 100.0] {
            let t = crown_transmittance(tau, 2.0);
            assert!(t.is_finite() && (0.0..=1.0).contains(&t));
        }
    }

    #[test]
    fn the_hot_spot_peaks_with_the_sun_behind_the_eye() {
        assert_eq!(hot_spot(1.0, 0.5, 4.0), 1.0);
        assert!(hot_spot(1.0 + 1e-12, 0.5, 4.0).is_finite(), "acos argument a hair above 1");
        let mut previous = 1.0;
        for k in 1..=20 {
            let f = hot_spot((k as f64 * 0.15).cos(), 0.5, 4.0);
            assert!(f < previous && f >= 0.5 - 1e-12, "decreasing towards 1 - a1");
            previous = f;
        }
    }

    #[test]
    fn neighbours_and_slopes_occlude_the_sky_within_bounds() {
        assert_eq!(neighbour_occlusion(5.0, -1.0), 1.0);
        assert_eq!(neighbour_occlusion(0.0, 3.0), 1.0);
        assert!((neighbour_occlusion(3.0, 3.0) - 0.5).abs() < 1e-12);
        assert!(neighbour_occlusion(10.0, 0.0) >= 0.0 && neighbour_occlusion(10.0, 0.0) < 1e-9, "r → 0: dense");
        assert!(neighbour_occlusion(10.0, 1e9) > 0.999_999, "r → ∞: sparse");
        assert_eq!(slope_occlusion(1.0), 1.0);
        assert!((slope_occlusion(0.0) - 0.5).abs() < 1e-12, "a vertical slope sees half the sky");
    }

    #[test]
    fn a_lone_unshadowed_leaf_under_a_known_sun_has_the_known_radiance() {
        let l = at(45.0);
        let albedo = Vec3::new(0.1, 0.2, 0.05);
        let got = tree_radiance(&l, &PAPER, albedo, 1.0, 0.0, 1.0, 1.0, 0.0, -1.0);
        let want = albedo * (l.sun_irradiance + l.sky_irradiance) / std::f32::consts::PI;
        assert!((got - want).abs().max_element() < 1e-7);
        // Inside the crown, away from the hot spot, in a dense forest on a slope: darker.
        let inside = tree_radiance(&l, &PAPER, albedo, 0.5, 0.2, 0.0, 0.8, 8.0, 3.0);
        assert!(inside.max_element() < 0.3 * got.max_element() && inside.is_finite());
    }
}
