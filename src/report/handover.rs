//! The hand-over from impostors to the terrain's canopy layer, measured as issue 11 measures
//! it: flat ground under a uniform stand, a camera 1,000 m up pitched 30° down, haze off, the
//! sun behind the camera (front-lit) or ahead of it (back-lit).
//!
//! The picture is rendered three ways: as the scene is (impostors out to `forest_distance_m`
//! R, the canopy layer fading in over its last fifth), with the canopy layer everywhere (the
//! impostors' reach cut to 1 m), and bare (no forest: the depth that tells tree pixels from
//! the floor). Per ring of distance from the eye (to where each pixel's ray meets the ground)
//! it sums the linear luminance (un-tone-mapped radiance) of the scene and of the canopy-only
//! picture, and of the scene's tree and floor pixels apart. Where impostors and canopy agree,
//! the two luminances match ring by ring.

use crate::app::headless::{HeadlessTarget, COLOR_FORMAT};
use crate::camera::CameraPose;
use crate::gpu::GpuContext;
use crate::lighting::luminance;
use crate::lightfield::textures::srgb_to_linear;
use crate::lightfield::SpeciesLightFields;
use crate::render::FrameInput;
use crate::scenario::SunKeyframe;
use crate::sun::{SunPath, SunPosition};
use crate::terrain::{Heightmap, Terrain};
use crate::{Renderer, Scene};
use glam::{DVec2, DVec3};

/// The flat ground's height and side, metres.
const GROUND_M: f64 = 100.0;
const SIDE_M: f64 = 20_000.0;
/// Where the camera stands, metres north of the ground's southern edge.
const CAMERA_Y_M: f64 = 3_000.0;
/// The camera's height above the ground and its pitch.
const ALTITUDE_M: f64 = 1_000.0;
const PITCH_DEG: f64 = -30.0;
const FOV_Y_DEG: f64 = 55.0;

/// One ring of distance from the eye.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ring {
    /// Where it starts, metres from the eye.
    pub from_m: f64,
    /// Pixels of ground in the ring.
    pub pixels: usize,
    /// Mean luminance of the scene.
    pub scene: f64,
    /// Mean luminance of the canopy-only picture.
    pub canopy: f64,
    /// The share of the scene's pixels that trees cover.
    pub tree_share: f64,
    /// Mean luminance of the tree pixels (NaN where there are none).
    pub tree: f64,
    /// Mean luminance of the other pixels, the floor between the trees (NaN where none).
    pub floor: f64,
    /// Mean linear radiance of the scene, red, green, blue.
    pub scene_rgb: [f64; 3],
    /// Mean linear radiance of the canopy-only picture.
    pub canopy_rgb: [f64; 3],
}

/// The set-up: `scene`'s first scattered layer alone (no placed trees), on flat ground at
/// `density_per_ha` everywhere, impostors to `reach_m`, haze off. `measure` sets the sun.
pub fn flat_stand(scene: &Scene, density_per_ha: f64, reach_m: f64) -> Scene {
    sloped_stand(scene, density_per_ha, reach_m, 0.0)
}

/// `flat_stand` on a plane rising `slope_deg` towards the north, where the camera looks (a
/// negative slope falls away from it), through the flat ground's height under the camera.
pub fn sloped_stand(scene: &Scene, density_per_ha: f64, reach_m: f64, slope_deg: f64) -> Scene {
    let mut s = scene.clone();
    let rise = slope_deg.to_radians().tan();
    let (south, north) = (GROUND_M - CAMERA_Y_M * rise, GROUND_M + (SIDE_M - CAMERA_Y_M) * rise);
    let hm = Heightmap::from_rows_north_first(2, 2, &[north as f32, north as f32, south as f32, south as f32], DVec2::ZERO, DVec2::splat(SIDE_M));
    s.terrain = Terrain::from_heightmap(hm, 32);
    s.height_range_m = (south.min(north), south.max(north));
    s.trees.clear();
    s.forest.truncate(1);
    s.render.visibility_m = 1.0e7;
    s.render.forest_distance_m = reach_m;
    for layer in &mut s.forest {
        layer.density_per_m2 = density_per_ha / 10_000.0;
        layer.slope_deg = (0.0, 90.0);
        layer.altitude_m = (-10_000.0, 10_000.0);
        layer.mask = None;
    }
    s
}

/// A rendered picture read back: each pixel's linear radiance (the tone map undone) and depth.
struct Picture {
    radiance: Vec<[f64; 3]>,
    depth: Vec<f32>,
}

impl Picture {
    fn luminance(&self, i: usize) -> f64 {
        luminance(self.radiance[i])
    }
}

fn render(ctx: &GpuContext, scene: &Scene, lightfields: &(impl SpeciesLightFields + ?Sized), input: &FrameInput, size: (u32, u32)) -> Picture {
    let mut renderer = Renderer::with_tree_mode(&ctx.device, &ctx.queue, scene, lightfields, COLOR_FORMAT, scene.render.trees);
    let target = HeadlessTarget::new(&ctx.device, size);
    renderer.stream_forest_now(scene, input);
    // The shadow maps of a frame out of sequence settle over its first frames.
    for _ in 0..3 {
        draw(ctx, &mut renderer, scene, input, &target);
    }
    Picture { radiance: radiance(&target.read_image(&ctx.device), scene), depth: target.read_depth(&ctx.device) }
}

/// Draws one frame of `scene` into `target` and copies its colour and depth for reading back,
/// waiting for the GPU to finish.
fn draw(ctx: &GpuContext, renderer: &mut Renderer, scene: &Scene, input: &FrameInput, target: &HeadlessTarget) {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    renderer.render(&ctx.queue, &mut encoder, scene, input, &target.targets(), None);
    target.copy_to_readback(&mut encoder);
    target.copy_depth_to_readback(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
}

/// `stand` with `sun` fixed in the sky.
fn under_sun(stand: &Scene, sun: SunPosition) -> Scene {
    let mut scene = stand.clone();
    scene.sun = SunPath::Keyframes(vec![SunKeyframe { t: 0.0, azimuth_deg: sun.azimuth_deg, elevation_deg: sun.elevation_deg }]);
    scene
}

/// The rise of `stand`'s ground (from `sloped_stand`) a metre northward, read back from its
/// plane.
fn ground_rise(stand: &Scene) -> f64 {
    let under = |y: f64| stand.terrain.heightmap.height_at(DVec2::new(SIDE_M / 2.0, y));
    (under(CAMERA_Y_M + 1_000.0) - under(CAMERA_Y_M)) / 1_000.0
}

/// The exposure of `scene`'s tone map, 1 − exp(−exposure·radiance) (`tonemap` in the shaders).
pub fn exposure(scene: &Scene) -> f64 {
    f64::from(crate::lighting::BASE_EXPOSURE) * scene.render.exposure
}

/// Each pixel's linear radiance before tone mapping, `scene`'s exposure undone (row by row).
pub fn radiance(img: &image::RgbaImage, scene: &Scene) -> Vec<[f64; 3]> {
    let exposure = exposure(scene);
    let decode = |v: u8| -(1.0 - f64::from(srgb_to_linear(v)).min(0.999)).ln() / exposure;
    img.pixels().map(|p| [decode(p[0]), decode(p[1]), decode(p[2])]).collect()
}

/// Distance from the camera to where pixel (x, y)'s ray meets the ground, a plane rising
/// northward by `rise` a metre (0: flat) through `GROUND_M` under the camera, if it does.
fn ground_distance(camera: &CameraPose, size: (u32, u32), x: u32, y: u32, rise: f64) -> Option<f64> {
    let (forward, right, up) = camera.basis();
    let t = (FOV_Y_DEG.to_radians() * 0.5).tan();
    let aspect = f64::from(size.0) / f64::from(size.1);
    let nx = (f64::from(x) + 0.5) / f64::from(size.0) * 2.0 - 1.0;
    let ny = 1.0 - (f64::from(y) + 0.5) / f64::from(size.1) * 2.0;
    let dir = forward + right * (nx * t * aspect) + up * (ny * t);
    let normal = DVec3::new(0.0, -rise, 1.0).normalize();
    let s = (GROUND_M - camera.position.z) * normal.z / dir.dot(normal);
    (s > 0.0).then(|| (dir * s).length())
}

/// The set-up's camera, `north_m` metres north of where it starts, looking north.
fn camera_at(north_m: f64) -> CameraPose {
    CameraPose { position: DVec3::new(SIDE_M / 2.0, CAMERA_Y_M + north_m, GROUND_M + ALTITUDE_M), heading_deg: 0.0, pitch_deg: PITCH_DEG, roll_deg: 0.0 }
}

/// The rings of `ring_m` from the eye up to `until_m` of `stand` (from `flat_stand`) at
/// `size`, under `sun` (the camera looks north: an azimuth of 180° lights the stand from
/// behind it, 0° from ahead). Each of the three pictures builds its own renderer, so that the
/// canopy-only and bare scenes get the plans and coverage maps they would have alone.
pub fn measure(ctx: &GpuContext, stand: &Scene, lightfields: &(impl SpeciesLightFields + ?Sized), sun: SunPosition, size: (u32, u32), ring_m: f64, until_m: f64) -> Vec<Ring> {
    let scene = under_sun(stand, sun);
    let mut canopy_only = scene.clone();
    canopy_only.render.forest_distance_m = 1.0;
    let mut bare = scene.clone();
    bare.forest.clear();
    let camera = camera_at(0.0);
    let rise = ground_rise(stand);
    let input = FrameInput { camera, fov_y_deg: FOV_Y_DEG, sim_time_s: 0.0, sun };
    let full = render(ctx, &scene, lightfields, &input, size);
    let canopy = render(ctx, &canopy_only, lightfields, &input, size);
    let ground = render(ctx, &bare, lightfields, &input, size);
    let count = (until_m / ring_m).ceil() as usize;
    // Per ring: pixels, Σ scene, Σ canopy, tree pixels, Σ tree, Σ floor, Σ scene RGB, Σ canopy RGB.
    let mut sums = vec![[0.0f64; 12]; count];
    for y in 0..size.1 {
        for x in 0..size.0 {
            let Some(d) = ground_distance(&camera, size, x, y, rise) else { continue };
            let Some(r) = sums.get_mut((d / ring_m) as usize) else { continue };
            let i = (y * size.0 + x) as usize;
            r[0] += 1.0;
            r[1] += full.luminance(i);
            r[2] += canopy.luminance(i);
            if full.depth[i] != ground.depth[i] {
                r[3] += 1.0;
                r[4] += full.luminance(i);
            } else {
                r[5] += full.luminance(i);
            }
            for c in 0..3 {
                r[6 + c] += full.radiance[i][c];
                r[9 + c] += canopy.radiance[i][c];
            }
        }
    }
    sums.iter()
        .enumerate()
        .filter(|(_, r)| r[0] > 0.0)
        .map(|(k, r)| {
            let floor = r[0] - r[3];
            Ring {
                from_m: k as f64 * ring_m,
                pixels: r[0] as usize,
                scene: r[1] / r[0],
                canopy: r[2] / r[0],
                tree_share: r[3] / r[0],
                tree: if r[3] > 0.0 { r[4] / r[3] } else { f64::NAN },
                floor: if floor > 0.0 { r[5] / floor } else { f64::NAN },
                scene_rgb: [r[6] / r[0], r[7] / r[0], r[8] / r[0]],
                canopy_rgb: [r[9] / r[0], r[10] / r[0], r[11] / r[0]],
            }
        })
        .collect()
}

/// Level flight over `stand` (from `flat_stand`): the camera flies north at `speed_m_s` for
/// `frames` frames `dt_s` apart, one renderer drawing them in sequence (its forest streamed,
/// its shadow maps refreshed, as a flight draws them), under `sun`. Per frame, the mean
/// linear luminance of the pixels whose ground lies in the band where the trees fade out and
/// the canopy layer fades in (0.8 R to R of the stand's `forest_distance_m`).
#[allow(clippy::too_many_arguments)]
pub fn band_means_in_flight(ctx: &GpuContext, stand: &Scene, lightfields: &(impl SpeciesLightFields + ?Sized), sun: SunPosition, size: (u32, u32), frames: u32, dt_s: f64, speed_m_s: f64) -> Vec<f64> {
    // Over a slope the ground under the camera would rise as it flies, and the band move.
    assert!(ground_rise(stand) == 0.0, "level flight is measured over flat ground (flat_stand)");
    let scene = under_sun(stand, sun);
    let reach = scene.render.forest_distance_m;
    let mut renderer = Renderer::with_tree_mode(&ctx.device, &ctx.queue, &scene, lightfields, COLOR_FORMAT, scene.render.trees);
    let target = HeadlessTarget::new(&ctx.device, size);
    // The ground is flat: each pixel's ground distance is the same in every frame.
    let band: Vec<bool> = (0..size.1)
        .flat_map(|y| (0..size.0).map(move |x| (x, y)))
        .map(|(x, y)| ground_distance(&camera_at(0.0), size, x, y, 0.0).is_some_and(|d| d >= 0.8 * reach && d < reach))
        .collect();
    (0..frames)
        .map(|k| {
            let t = f64::from(k) * dt_s;
            let input = FrameInput { camera: camera_at(speed_m_s * t), fov_y_deg: FOV_Y_DEG, sim_time_s: t, sun };
            renderer.stream_forest_now(&scene, &input);
            draw(ctx, &mut renderer, &scene, &input, &target);
            let lum: Vec<f64> = radiance(&target.read_image(&ctx.device), &scene).into_iter().map(luminance).collect();
            let (sum, n) = lum.iter().zip(&band).filter(|(_, b)| **b).fold((0.0, 0usize), |(s, n), (l, _)| (s + l, n + 1));
            sum / n.max(1) as f64
        })
        .collect()
}

/// Issue 11's range invariance: `stand` (from `flat_stand`) under `sun` at `size`, rendered
/// with impostors to `reach_m` and to `far_reach_m`, each picture as displayed and blurred
/// over the stand's tree spacing (a box at least that wide where the ground is `reach_m`
/// away), compared in 32 × 32 blocks over the pixels whose ground lies between the two
/// reaches: there one picture shows impostors and the other the canopy layer.
pub fn range_invariance(ctx: &GpuContext, stand: &Scene, lightfields: &(impl SpeciesLightFields + ?Sized), sun: SunPosition, size: (u32, u32), reach_m: f64, far_reach_m: f64) -> Vec<super::profile::Block> {
    let scene = under_sun(stand, sun);
    let camera = camera_at(0.0);
    let rise = ground_rise(stand);
    let input = FrameInput { camera, fov_y_deg: FOV_Y_DEG, sim_time_s: 0.0, sun };
    let exposure = exposure(&scene);
    let density = scene.forest.iter().map(|l| l.density_per_m2).sum::<f64>();
    let spacing_m = 1.0 / density.max(1e-9).sqrt();
    let pixel_rad = FOV_Y_DEG.to_radians() / f64::from(size.1);
    let across_px = spacing_m / (reach_m * pixel_rad);
    let radius = ((across_px - 1.0) / 2.0).ceil().max(1.0) as u32;
    let displayed = |reach: f64| {
        let mut s = scene.clone();
        s.render.forest_distance_m = reach;
        let picture = render(ctx, &s, lightfields, &input, size);
        let display: Vec<[f64; 3]> = picture.radiance.iter().map(|&p| super::profile::displayed(p, exposure)).collect();
        super::profile::box_blur(&display, size, radius)
    };
    let near = displayed(reach_m);
    let far = displayed(far_reach_m);
    let compared: Vec<bool> = (0..size.1)
        .flat_map(|y| (0..size.0).map(move |x| (x, y)))
        .map(|(x, y)| ground_distance(&camera, size, x, y, rise).is_some_and(|d| d >= reach_m && d < far_reach_m))
        .collect();
    super::profile::compare_blocks(&near, &far, &compared, size)
}
