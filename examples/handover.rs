//! The hand-over from impostors to the terrain's canopy layer, measured as issue 11 measures
//! it: flat ground under a uniform stand, a camera 1,000 m up pitched 30° down, haze off, the
//! sun 45° high behind the camera (front-lit) and ahead of it (back-lit).
//!
//! Each picture is rendered three ways: as the scene is (impostors out to `forest_distance_m`
//! R, the canopy layer fading in over its last fifth), with the canopy layer everywhere (the
//! impostors' reach cut to 1 m), and bare (no forest, for the depth that tells tree pixels from
//! the floor). Per 100 m of ground distance from 0.5 R to 3 R it prints the mean linear
//! luminance (un-tone-mapped radiance) of the scene and of the canopy-only picture, and, for
//! the scene, the share of pixels that trees cover and the luminance of the tree and floor
//! pixels apart. Where impostors and canopy agree, the two luminances match ring by ring.
//!
//! ```text
//! cargo run --release --example handover -- 640x360 300
//! ```

use glam::{DVec2, DVec3};
use sylva::app::headless::HeadlessTarget;
use sylva::lightfield::LightFieldBake;
use sylva::render::FrameInput;
use sylva::scenario::SunKeyframe;
use sylva::sun::SunPath;
use sylva::sun::SunPosition;
use sylva::terrain::{Heightmap, Terrain};
use sylva::camera::CameraPose;
use sylva::{Renderer, Scene};

const GROUND_M: f64 = 100.0;
const SIDE_M: f64 = 30_000.0;
const RING_M: f64 = 100.0;

struct Picture {
    /// Linear luminance per pixel, un-tone-mapped.
    luminance: Vec<f64>,
    depth: Vec<f32>,
}

fn render(ctx: &sylva::gpu::GpuContext, scene: &Scene, lightfields: &[LightFieldBake], input: &FrameInput, size: (u32, u32)) -> Picture {
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, scene, lightfields, sylva::app::headless::COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, size);
    renderer.stream_forest_now(scene, input);
    // The shadow maps of a frame out of sequence settle over its first frames.
    for _ in 0..3 {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        renderer.render(&ctx.queue, &mut encoder, scene, input, &target.targets(), None);
        target.copy_to_readback(&mut encoder);
        target.copy_depth_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    }
    let exposure = f64::from(sylva::lighting::BASE_EXPOSURE) * scene.render.exposure;
    let decode = |v: u8| {
        let c = f64::from(v) / 255.0;
        let linear = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
        -(1.0 - linear.min(0.999)).ln() / exposure
    };
    let img = target.read_image(&ctx.device);
    let luminance = img.pixels().map(|p| 0.2126 * decode(p[0]) + 0.7152 * decode(p[1]) + 0.0722 * decode(p[2])).collect();
    Picture { luminance, depth: target.read_depth(&ctx.device) }
}

/// Distance from the camera to where pixel (x, y)'s ray meets the flat ground, if it does.
fn ground_distance(camera: &CameraPose, fov_y_deg: f64, size: (u32, u32), x: u32, y: u32) -> Option<f64> {
    let (forward, right, up) = camera.basis();
    let t = (fov_y_deg.to_radians() * 0.5).tan();
    let aspect = f64::from(size.0) / f64::from(size.1);
    let nx = (f64::from(x) + 0.5) / f64::from(size.0) * 2.0 - 1.0;
    let ny = 1.0 - (f64::from(y) + 0.5) / f64::from(size.1) * 2.0;
    let dir = forward + right * (nx * t * aspect) + up * (ny * t);
    let s = (GROUND_M - camera.position.z) / dir.z;
    (s > 0.0).then(|| (dir * s).length())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size = args.first().map_or("640x360", String::as_str);
    let density_per_ha: f64 = args.get(1).map_or(Ok(300.0), |d| d.parse())?;
    let (w, h) = size.split_once('x').ok_or_else(|| anyhow::anyhow!("size {size}: expected WxH"))?;
    let size = sylva::scenario::check_image_size(w.parse()?, h.parse()?).map_err(anyhow::Error::msg)?;
    let ctx = sylva::gpu::create_headless(None)?;
    let dense = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/dense.ron");
    let mut scene = Scene::build(&sylva::scenario::load_file(&dense)?)?;
    let hm = Heightmap::from_rows_north_first(2, 2, &[GROUND_M as f32; 4], DVec2::ZERO, DVec2::splat(SIDE_M));
    scene.terrain = Terrain::from_heightmap(hm, 32);
    scene.height_range_m = (GROUND_M, GROUND_M);
    scene.render.visibility_m = 1.0e7;
    for layer in &mut scene.forest {
        layer.density_per_m2 = density_per_ha / 10_000.0;
        layer.slope_deg = (0.0, 90.0);
        layer.altitude_m = (0.0, 1_000.0);
    }
    if let Some(reach) = args.get(2) {
        scene.render.forest_distance_m = reach.parse()?;
    }
    if args.get(3).is_some_and(|a| a == "no-billboards") {
        scene.render.impostor.far_mode = scene.render.trees;
    }
    let reach = scene.render.forest_distance_m;
    let cache = sylva::app::bake::default_cache_dir();
    let lightfields: Vec<LightFieldBake> = sylva::app::bake::cook_scene(&ctx, &scene, Some(&cache))?.into_iter().map(|c| c.bake).collect();
    let camera = CameraPose { position: DVec3::new(SIDE_M / 2.0, 4_000.0, GROUND_M + 1_000.0), heading_deg: 0.0, pitch_deg: -30.0, roll_deg: 0.0 };
    let fov_y_deg = 55.0;
    let mut canopy_only = scene.clone();
    canopy_only.render.forest_distance_m = 1.0;
    let mut bare = scene.clone();
    bare.forest.clear();
    println!("{density_per_ha} trees/ha, impostors to R = {reach:.0} m (the band from {:.0} m), {}x{}", 0.8 * reach, size.0, size.1);
    for (name, azimuth_deg) in [("front-lit (sun behind)", 180.0), ("back-lit (sun ahead)", 0.0)] {
        let sun = SunPosition { azimuth_deg, elevation_deg: 45.0 };
        for s in [&mut scene, &mut canopy_only, &mut bare] {
            s.sun = SunPath::Keyframes(vec![SunKeyframe { t: 0.0, azimuth_deg, elevation_deg: 45.0 }]);
        }
        let input = FrameInput { camera, fov_y_deg, sim_time_s: 0.0, sun };
        let full = render(&ctx, &scene, &lightfields, &input, size);
        let canopy = render(&ctx, &canopy_only, &lightfields, &input, size);
        let ground = render(&ctx, &bare, &lightfields, &input, size);
        let rings = (3.0 * reach / RING_M).ceil() as usize;
        // Per ring: pixels, Σ scene, Σ canopy, tree pixels, Σ tree luminance, Σ floor luminance.
        let mut sums = vec![[0.0f64; 6]; rings];
        for y in 0..size.1 {
            for x in 0..size.0 {
                let Some(d) = ground_distance(&camera, fov_y_deg, size, x, y) else { continue };
                let ring = (d / RING_M) as usize;
                if d < 0.3 * reach || ring >= rings {
                    continue;
                }
                let i = (y * size.0 + x) as usize;
                let is_tree = full.depth[i] != ground.depth[i];
                let r = &mut sums[ring];
                r[0] += 1.0;
                r[1] += full.luminance[i];
                r[2] += canopy.luminance[i];
                if is_tree {
                    r[3] += 1.0;
                    r[4] += full.luminance[i];
                } else {
                    r[5] += full.luminance[i];
                }
            }
        }
        println!("\n{name}\n  ring m   pixels   scene   canopy   scene/canopy   tree share   tree L   floor L");
        for (k, r) in sums.iter().enumerate().filter(|(_, r)| r[0] > 0.0) {
            let floor = r[0] - r[3];
            println!(
                "  {:>6.0}  {:>7.0}  {:>6.4}  {:>7.4}  {:>13.3}  {:>11.3}  {:>7.4}  {:>8.4}",
                k as f64 * RING_M,
                r[0],
                r[1] / r[0],
                r[2] / r[0],
                r[1] / r[2],
                r[3] / r[0],
                if r[3] > 0.0 { r[4] / r[3] } else { f64::NAN },
                if floor > 0.0 { r[5] / floor } else { f64::NAN }
            );
        }
    }
    Ok(())
}
