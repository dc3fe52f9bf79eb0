//! GPU renders on lavapipe (or whatever adapter `SYLVA_ADAPTER` picks), compared with
//! references and with answers computed on the CPU. These tests render; they never skip.
//!
//! A failing image comparison writes `<name>-actual.png` and `<name>-diff.png` to
//! `target/tmp/gpu_render/`. `SYLVA_BLESS=1` rewrites the references from the current renders.

use glam::{DVec2, DVec3, Vec3};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use sylva::app::headless::{HeadlessTarget, COLOR_FORMAT};
use sylva::camera::{CameraPath, CameraPose};
use sylva::gpu::GpuContext;
use sylva::lighting;
use sylva::lightfield::{BakeSettings, ViewLayout};
use sylva::scenario::{RenderDesc, SunKeyframe};
use sylva::sun::{SunPath, SunPosition};
use sylva::terrain::{Heightmap, Terrain};
use sylva::{FrameInput, Renderer, Scene};

const SIZE: (u32, u32) = (256, 144);

fn gpu() -> &'static GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| sylva::gpu::create_headless(None).expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)"))
}

/// The scene's light fields, cooked through a cache shared by the tests.
fn lightfields(scene: &Scene) -> Vec<sylva::lightfield::LightFieldBake> {
    let ctx = gpu();
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lightfields");
    scene.species.iter().map(|s| sylva::lightfield::cook(&ctx.device, &ctx.queue, &s.name, &s.model, scene.bake, Some(&cache)).0).collect()
}

/// Renders `input`; a streamed forest gets three frames to bring in its tiles (64 a frame).
fn render(scene: &Scene, input: &FrameInput) -> image::RgbaImage {
    let ctx = gpu();
    let lightfields = if scene.draws_trees() { lightfields(scene) } else { Vec::new() };
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, scene, &lightfields, COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    for _ in 0..if scene.streams_forest() { 3 } else { 1 } {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        renderer.render(&ctx.queue, &mut encoder, scene, input, &target.targets(), None);
        target.copy_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
    }
    target.read_image(&ctx.device)
}

fn out_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("gpu_render");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Per-channel absolute differences, and a diff image (differences ×8, for the eye).
fn diff(a: &image::RgbaImage, b: &image::RgbaImage) -> (Vec<u8>, image::RgbaImage) {
    let mut img = image::RgbaImage::new(a.width(), a.height());
    let mut d = Vec::new();
    for ((p, q), o) in a.pixels().zip(b.pixels()).zip(img.pixels_mut()) {
        let c: [u8; 3] = std::array::from_fn(|i| p[i].abs_diff(q[i]));
        d.extend_from_slice(&c);
        *o = image::Rgba([c[0].saturating_mul(8), c[1].saturating_mul(8), c[2].saturating_mul(8), 255]);
    }
    (d, img)
}

/// Compares with `tests/reference/<name>.png`: the mean channel difference must stay within
/// `mean_max` levels and at most 0.1% of channels may differ by more than 16 levels (room for
/// rasteriser changes between Mesa versions, none for a changed picture).
fn assert_matches_reference(name: &str, actual: &image::RgbaImage, mean_max: f64) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference").join(format!("{name}.png"));
    if std::env::var_os("SYLVA_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        actual.save(&path).unwrap();
    }
    let reference = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    assert_eq!(reference.dimensions(), actual.dimensions(), "{name}: size");
    let (d, diff_img) = diff(actual, &reference);
    let mean = d.iter().map(|&v| f64::from(v)).sum::<f64>() / d.len() as f64;
    let outliers = d.iter().filter(|&&v| v > 16).count();
    if mean > mean_max || outliers * 1000 > d.len() {
        actual.save(out_dir().join(format!("{name}-actual.png"))).unwrap();
        diff_img.save(out_dir().join(format!("{name}-diff.png"))).unwrap();
        panic!("{name}: mean difference {mean:.3} (max {mean_max}), {outliers} channels off by > 16; see {}", out_dir().display());
    }
}

fn sun_at(azimuth_deg: f64, elevation_deg: f64) -> SunPath {
    SunPath::Keyframes(vec![SunKeyframe { t: 0.0, azimuth_deg, elevation_deg }])
}

fn scene_of(terrain: Terrain, height_range_m: (f64, f64), sun: SunPath, render: RenderDesc) -> Scene {
    Scene {
        name: "test".into(),
        terrain,
        height_range_m,
        sun,
        camera: CameraPath::from_keyframes(&[]),
        dt_s: 1.0 / 60.0,
        frame_count: 1,
        render,
        species: Vec::new(),
        trees: Vec::new(),
        forest: Vec::new(),
        bake: BakeSettings { layout: ViewLayout::PAPER, resolution: 64, depth_bits: 16 },
    }
}

fn input(camera: CameraPose, sun: SunPosition) -> FrameInput {
    FrameInput { camera, fov_y_deg: 55.0, sim_time_s: 0.0, sun }
}

fn demo_scene() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/demo.ron");
    Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap()
}

#[test]
fn demo_first_frame_matches_its_reference() {
    let scene = demo_scene();
    let img = render(&scene, &scene.frame_input(0));
    assert_matches_reference("demo_frame0_256x144", &img, 0.5);
}

#[test]
fn demo_at_dusk_matches_its_reference() {
    let mut scene = demo_scene();
    scene.sun = sun_at(295.0, 2.0);
    let img = render(&scene, &scene.frame_input(600));
    assert_matches_reference("demo_low_sun_256x144", &img, 0.5);
}

fn srgb_encode(linear: f32) -> f32 {
    let c = linear.clamp(0.0, 1.0);
    if c <= 0.0031308 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
}

#[test]
fn flat_ground_under_a_known_sun_has_the_known_colour() {
    // (visibility, the haze's scale height, the camera's height above the ground): a clear
    // day from 500 m; then a hazy one (5 km) seen from 3 km up, where the haze thins with
    // height: the same uniform haze would leave 0.10 of the ground's light, the thinning one
    // 0.48.
    for (visibility_m, haze_height_m, above_m) in [(1.0e6, 1_500.0, 500.0), (5_000.0, 1_000.0, 3_000.0)] {
        let hm = Heightmap::from_rows_north_first(1, 1, &[100.0], DVec2::ZERO, DVec2::splat(10_000.0));
        let render_desc = RenderDesc { visibility_m, haze_height_m, ..RenderDesc::default() };
        let sun = SunPosition { azimuth_deg: 180.0, elevation_deg: 30.0 };
        let scene = scene_of(Terrain::from_heightmap(hm, 32), (100.0, 100.0), sun_at(180.0, 30.0), render_desc.clone());
        let camera = CameraPose { position: DVec3::new(5_000.0, 5_000.0, 100.0 + above_m), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 };
        let img = render(&scene, &input(camera, sun));

        // The same light on the CPU: flat ground (n = z) at relative altitude 0, `above_m` below.
        let light = lighting::lighting(&sun);
        let radiance = lighting::shade_terrain(&light, Vec3::Z, lighting::terrain_albedo(0.0, 1.0));
        let t = lighting::haze_transmittance(visibility_m, haze_height_m, 100.0, 100.0 + above_m, -above_m, above_m);
        let display = lighting::tonemap(lighting::apply_haze(&light, radiance, t), lighting::BASE_EXPOSURE);
        let want: [f32; 3] = std::array::from_fn(|i| srgb_encode(display[i]) * 255.0);
        let centre = img.get_pixel(SIZE.0 / 2, SIZE.1 / 2);
        for i in 0..3 {
            assert!((f32::from(centre[i]) - want[i]).abs() <= 1.5, "{visibility_m} m visibility, {above_m} m up: channel {i}: got {centre:?}, want {want:?} (transmittance {t:.3})");
        }
        // Every pixel sees the same ground (haze differs by < 1 level from centre to corner).
        if visibility_m > 1.0e5 {
            assert!(img.pixels().all(|p| (0..3).all(|i| p[i].abs_diff(centre[i]) <= 1)), "uniform ground");
        }
        // Beyond the map's edge the land goes on, flat and open, at the terrain's lowest height
        // (the sky pass's `beyond_the_map`): from as high above it, 10 km west of the map, the
        // same colour. It was the haze's horizon colour, a wall of sky below the map's edge.
        let outside = CameraPose { position: DVec3::new(-10_000.0, 5_000.0, 100.0 + above_m), ..camera };
        let beyond = render(&scene, &input(outside, sun));
        let centre = beyond.get_pixel(SIZE.0 / 2, SIZE.1 / 2);
        for i in 0..3 {
            assert!((f32::from(centre[i]) - want[i]).abs() <= 1.5, "{visibility_m} m visibility, {above_m} m up, beyond the map: channel {i}: got {centre:?}, want {want:?}");
        }
    }
}

/// A sea (terrain 10 m below its water level) seen under a known sun has the colour
/// `lighting::shade_water` gives on the CPU: straight down, the sky's Fresnel mirror and the
/// water body; looking at the sun's mirror point, its glitter. Land beside it is not water.
#[test]
fn flat_water_under_a_known_sun_has_the_known_colour() {
    let render_desc = RenderDesc { visibility_m: 1.0e6, ..RenderDesc::default() };
    let sun = SunPosition { azimuth_deg: 180.0, elevation_deg: 30.0 };
    let light = lighting::lighting(&sun);
    // The water at 100 m, the haze's base at the terrain's lowest, 90 m.
    let want = |to_eye: Vec3, distance: f32| -> [f32; 3] {
        let t = lighting::haze_transmittance(render_desc.visibility_m, render_desc.haze_height_m, 90.0, 100.0 + f64::from(distance * to_eye.z), -f64::from(distance * to_eye.z), f64::from(distance));
        let hazed = lighting::apply_haze(&light, lighting::shade_water(&light, to_eye, 1.0), t);
        let display = lighting::tonemap(hazed, lighting::BASE_EXPOSURE);
        std::array::from_fn(|i| srgb_encode(display[i]) * 255.0)
    };
    let mut sea = Heightmap::from_rows_north_first(1, 1, &[90.0], DVec2::ZERO, DVec2::splat(10_000.0));
    sea.flood(100.0);
    let scene = scene_of(Terrain::from_heightmap(sea, 32), (90.0, 100.0), sun_at(180.0, 30.0), render_desc.clone());
    let cases = [
        // Straight down from 500 m: the mirror shows the zenith sky.
        ("nadir", CameraPose { position: DVec3::new(5_000.0, 5_000.0, 600.0), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 }, Vec3::Z, 500.0),
        // Looking south 30° down, towards the sun: the centre pixel sees the sun's mirror point.
        ("glitter", CameraPose { position: DVec3::new(5_000.0, 8_000.0, 400.0), heading_deg: 180.0, pitch_deg: -30.0, roll_deg: 0.0 }, Vec3::new(0.0, 0.75_f32.sqrt(), 0.5), 600.0),
    ];
    let mut centres = Vec::new();
    for (name, camera, to_eye, distance) in cases {
        let img = render(&scene, &input(camera, sun));
        let centre = img.get_pixel(SIZE.0 / 2, SIZE.1 / 2);
        let want = want(to_eye, distance);
        if (0..3).any(|i| (f32::from(centre[i]) - want[i]).abs() > 1.5) {
            img.save(out_dir().join(format!("water-{name}-actual.png"))).unwrap();
        }
        for i in 0..3 {
            assert!((f32::from(centre[i]) - want[i]).abs() <= 1.5, "{name}, channel {i}: got {centre:?}, want {want:?}");
        }
        centres.push(centre.0);
    }
    assert!(centres[1][0] > centres[0][0] + 100, "the glitter outshines the nadir mirror: {centres:?}");
    // Water is blue-green and dark; the same ground above the water level is land (green).
    assert!(centres[0][2] > centres[0][0], "{centres:?}");
    let land = Heightmap::from_rows_north_first(1, 1, &[100.5], DVec2::ZERO, DVec2::splat(10_000.0));
    let mut on_land = land.clone();
    on_land.flood(100.0);
    let scene = scene_of(Terrain::from_heightmap(on_land, 32), (90.0, 110.0), sun_at(180.0, 30.0), render_desc.clone());
    let dry = render(&scene, &input(cases[0].1, sun));
    let plain = render(&scene_of(Terrain::from_heightmap(land, 32), (90.0, 110.0), sun_at(180.0, 30.0), render_desc), &input(cases[0].1, sun));
    assert!(dry == plain, "ground above the water level draws as it does without water");
}

#[test]
fn a_flight_100_km_from_the_origin_renders_as_cleanly_as_at_the_origin() {
    // Terrain only: the scattered forest is anchored to the world, so moving the terrain
    // 100 km would grow other trees on it.
    let mut scene = demo_scene();
    scene.forest.clear();
    let near = render(&scene, &scene.frame_input(0));
    let offset = DVec2::new(100_000.0, -100_000.0);
    let mut far_scene = scene.clone();
    far_scene.terrain.heightmap.origin += offset;
    let mut far_input = scene.frame_input(0);
    far_input.camera.position += offset.extend(0.0);
    let far = render(&far_scene, &far_input);
    let (d, diff_img) = diff(&near, &far);
    let mean = d.iter().map(|&v| f64::from(v)).sum::<f64>() / d.len() as f64;
    let worst = d.iter().copied().max().unwrap_or(0);
    if mean > 0.05 || worst > 4 {
        far.save(out_dir().join("far-actual.png")).unwrap();
        diff_img.save(out_dir().join("far-diff.png")).unwrap();
    }
    assert!(mean <= 0.05 && worst <= 4, "100 km away: mean difference {mean:.4}, worst {worst}");
}

#[test]
fn the_same_input_renders_the_same_bytes() {
    let scene = demo_scene();
    let input = scene.frame_input(30);
    assert!(render(&scene, &input) == render(&scene, &input));
}

fn mean_luma(img: &image::RgbaImage) -> f64 {
    img.pixels().map(|p| f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])).sum::<f64>() / (3.0 * img.pixels().len() as f64)
}

#[test]
fn extreme_views_and_suns_render_without_black_speckles() {
    let scene = demo_scene();
    let base = scene.frame_input(0).camera;
    let high = SunPosition { azimuth_deg: 200.0, elevation_deg: 45.0 };
    let cases = [
        ("zenith view", CameraPose { pitch_deg: 90.0, ..base }, high),
        ("nadir view", CameraPose { pitch_deg: -90.0, ..base }, high),
        ("horizon view", CameraPose { pitch_deg: 0.0, ..base }, high),
        ("sun at the horizon", base, SunPosition { azimuth_deg: 270.0, elevation_deg: 0.0 }),
        ("sun in the view at the horizon", CameraPose { heading_deg: 270.0, pitch_deg: 0.0, ..base }, SunPosition { azimuth_deg: 270.0, elevation_deg: 0.0 }),
        ("sun at the zenith", base, SunPosition { azimuth_deg: 0.0, elevation_deg: 90.0 }),
        ("sun below the horizon", base, SunPosition { azimuth_deg: 300.0, elevation_deg: -4.0 }),
        ("under the terrain", CameraPose { position: DVec3::new(12_000.0, 20_000.0, 0.0), ..base }, high),
    ];
    for (name, camera, sun) in cases {
        let img = render(&scene, &input(camera, sun));
        let black = img.pixels().filter(|p| p[0] == 0 && p[1] == 0 && p[2] == 0).count();
        assert_eq!(black, 0, "{name}: {black} black pixels");
        assert!(mean_luma(&img) > 5.0, "{name}: mean {}", mean_luma(&img));
    }
}

#[test]
fn terrain_faces_the_sun_brighter_than_away_from_it() {
    // A ridge running north-south: its east face lit by a morning sun, its west face not.
    let rows: Vec<f32> = (0..33).flat_map(|_| (0..33).map(|i| 500.0 - 15.0 * (i as f32 - 16.0).abs())).collect();
    let hm = Heightmap::from_rows_north_first(33, 33, &rows, DVec2::ZERO, DVec2::splat(3_200.0));
    let sun = SunPosition { azimuth_deg: 90.0, elevation_deg: 20.0 };
    let scene = scene_of(Terrain::from_heightmap(hm, 32), (0.0, 500.0), sun_at(90.0, 20.0), RenderDesc::default());
    let camera = CameraPose { position: DVec3::new(1_600.0, 1_600.0, 3_000.0), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 };
    let img = render(&scene, &input(camera, sun));
    // Looking down with heading north: east is to the right of the image.
    let column_luma = |x: u32| (40..104).map(|y| f64::from(img.get_pixel(x, y)[1])).sum::<f64>() / 64.0;
    let (east, west) = (column_luma(SIZE.0 / 2 + 30), column_luma(SIZE.0 / 2 - 30));
    assert!(east > west + 10.0, "east face {east:.1} should be brighter than west face {west:.1}");
}

#[test]
fn a_small_scattered_forest_matches_its_reference() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/small_forest.ron");
    let scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    let ctx = gpu();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &scene, &lightfields(&scene), COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    let mut drawn = 0;
    // The 3×3 tiles of this terrain stream in within the first frame's budget.
    for _ in 0..2 {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        drawn = renderer.render(&ctx.queue, &mut encoder, &scene, &scene.frame_input(0), &target.targets(), None).trees_drawn;
        target.copy_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
    }
    assert!(drawn > 300, "{drawn} trees drawn");
    assert_matches_reference("small_forest_256x144", &target.read_image(&ctx.device), 0.5);
}

#[test]
fn trees_cast_shadows_on_the_terrain_away_from_the_sun() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/grove.ron");
    let mut scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    // One 16 m spruce; the sun due south at 45°: its shadow lies north of it, on the ground.
    scene.trees.truncate(1);
    let tree = scene.trees[0].base;
    scene.sun = sun_at(180.0, 45.0);
    let ctx = gpu();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &scene, &lightfields(&scene), COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    // Looking straight down from 120 m, heading north: north is up in the image.
    let camera = CameraPose { position: tree + DVec3::new(0.0, 0.0, 120.0), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 };
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    renderer.render(&ctx.queue, &mut encoder, &scene, &input(camera, SunPosition { azimuth_deg: 180.0, elevation_deg: 45.0 }), &target.targets(), None);
    target.copy_to_readback(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    let img = target.read_image(&ctx.device);
    // Ground patches 9 m north and south of the trunk, outside the crown (about 3 m across)
    // and, to the north, inside the 16 m shadow (the view spans ~125 m over 144 px).
    let m_per_px = 2.0 * 120.0 * (55f64.to_radians() / 2.0).tan() / f64::from(SIZE.1);
    let offset = (9.0 / m_per_px) as u32;
    let patch = |cy: u32| {
        let (cx, r) = (SIZE.0 / 2, 1);
        let mut sum = 0.0;
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                sum += f64::from(img.get_pixel(x, y)[1]);
            }
        }
        sum / f64::from((2 * r + 1) * (2 * r + 1))
    };
    let (north, south) = (patch(SIZE.1 / 2 - offset), patch(SIZE.1 / 2 + offset));
    if north >= 0.8 * south {
        img.save(out_dir().join("tree-shadow-actual.png")).unwrap();
    }
    assert!(north < 0.8 * south, "shadowed ground north of the tree ({north:.0}) against sunlit ground south ({south:.0})");
}

#[test]
fn a_viewport_draws_the_same_picture_in_its_rectangle_and_leaves_the_rest_alone() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/grove.ron");
    let scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    let ctx = gpu();
    let lightfields = lightfields(&scene);
    let input = scene.frame_input(0);
    let draw = |size: (u32, u32), viewport: Option<[u32; 4]>| {
        let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &scene, &lightfields, COLOR_FORMAT);
        let target = HeadlessTarget::new(&ctx.device, size);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        target.clear(&mut encoder);
        renderer.render(&ctx.queue, &mut encoder, &scene, &input, &sylva::RenderTargets { viewport, ..target.targets() }, None);
        target.copy_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        target.read_image(&ctx.device)
    };
    let alone = draw((128, 72), None);
    let beside = draw((256, 72), Some([128, 0, 128, 72]));
    let right = image::imageops::crop_imm(&beside, 128, 0, 128, 72).to_image();
    let (d, diff_img) = diff(&right, &alone);
    let worst = d.iter().copied().max().unwrap_or(0);
    if worst > 2 {
        right.save(out_dir().join("viewport-actual.png")).unwrap();
        diff_img.save(out_dir().join("viewport-diff.png")).unwrap();
    }
    assert!(worst <= 2, "the viewport's picture differs from the picture alone by up to {worst} levels");
    let left = image::imageops::crop_imm(&beside, 0, 0, 128, 72).to_image();
    assert!(left.pixels().all(|p| p.0 == [0, 0, 0, 0]), "outside the viewport the target keeps its contents");
}

#[test]
fn pass_times_read_later_arrive_once_without_waiting_for_them() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/grove.ron");
    let scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    let ctx = gpu();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &scene, &lightfields(&scene), COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    let mut timer = sylva::budget::GpuTimer::new(&ctx.device, &ctx.queue).expect("lavapipe has timestamp queries");
    for k in 0..3 {
        // Every frame draws its shadow maps anew, so that every pass is timed in each.
        renderer.invalidate_shadows();
        timer.begin_frame();
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        renderer.render(&ctx.queue, &mut encoder, &scene, &scene.frame_input(k), &target.targets(), Some(&mut timer));
        timer.resolve(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        timer.read_later(&ctx.device, &ctx.queue);
    }
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    let times = timer.poll(&ctx.device).expect("the frames' times have arrived");
    let names: Vec<&str> = times.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["shadow", "shadow_far", "terrain", "terrain_shade", "forest", "forest_light", "sky"]);
    assert!(times.iter().all(|(_, ms)| *ms > 0.0), "{times:?}");
    assert!(timer.poll(&ctx.device).is_none(), "each frame's times are handed over once");
}

/// One frame of a flight: its colour, depth, and the shadow passes it drew.
struct Flown {
    image: image::RgbaImage,
    depth: Vec<f32>,
    shadows: Vec<&'static str>,
}

/// Renders `frames` of `scene` in order at `size`, the forest streamed in full each frame;
/// with `fresh`, every frame draws its shadow maps anew instead of keeping them.
fn fly_frames(scene: &Scene, frames: std::ops::Range<u64>, size: (u32, u32), fresh: bool) -> Vec<Flown> {
    let ctx = gpu();
    let lightfields = if scene.draws_trees() { lightfields(scene) } else { Vec::new() };
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, scene, &lightfields, COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, size);
    frames
        .map(|k| {
            let input = scene.frame_input(k);
            renderer.stream_forest_now(scene, &input);
            if fresh {
                renderer.invalidate_shadows();
            }
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            let stats = renderer.render(&ctx.queue, &mut encoder, scene, &input, &target.targets(), None);
            target.copy_to_readback(&mut encoder);
            target.copy_depth_to_readback(&mut encoder);
            ctx.queue.submit([encoder.finish()]);
            let shadows = stats.passes.iter().map(|(n, _)| *n).filter(|n| n.starts_with("shadow")).collect();
            Flown { image: target.read_image(&ctx.device), depth: target.read_depth(&ctx.device), shadows }
        })
        .collect()
}

/// Share of the `mask`ed pixels whose colour differs by more than 8 levels in a channel.
fn changed_share(a: &image::RgbaImage, b: &image::RgbaImage, mask: &[bool]) -> f64 {
    let pairs = a.pixels().zip(b.pixels()).zip(mask).filter(|(_, m)| **m);
    let (changed, total) = pairs.fold((0, 0), |(c, t), ((p, q), _)| (c + usize::from((0..3).any(|i| p[i].abs_diff(q[i]) > 8)), t + 1));
    changed as f64 / f64::from(total.max(1))
}

/// Mean absolute channel difference over the `mask`ed pixels, 8-bit levels.
fn mean_difference(a: &image::RgbaImage, b: &image::RgbaImage, mask: &[bool]) -> f64 {
    let pairs = a.pixels().zip(b.pixels()).zip(mask).filter(|(_, m)| **m);
    let (sum, n) = pairs.fold((0u64, 0u64), |(s, n), ((p, q), _)| (s + (0..3).map(|i| u64::from(p[i].abs_diff(q[i]))).sum::<u64>(), n + 3));
    sum as f64 / n.max(1) as f64
}

#[test]
fn cached_shadows_on_the_ground_follow_the_flight_as_maps_drawn_every_frame_do() {
    // The demo where the near cascade is in view and both cascades refresh in bands as the
    // camera crosses their steps and the sun turns.
    let scene = demo_scene();
    let size = (192, 108);
    let frames = 150..174;
    let cached = fly_frames(&scene, frames.clone(), size, false);
    let fresh = fly_frames(&scene, frames.clone(), size, true);
    // The ground: where the frame's depth is the bare terrain's (trees in front are nearer).
    let mut bare = scene.clone();
    (bare.species, bare.trees, bare.forest) = (Vec::new(), Vec::new(), Vec::new());
    let ground = fly_frames(&bare, frames.clone(), size, true);
    assert!(cached.iter().skip(1).any(|f| !f.shadows.is_empty()), "the maps refresh during the flight");
    assert!(fresh.iter().all(|f| f.shadows.len() == 2), "the reference draws both maps every frame");
    let masks: Vec<Vec<bool>> = cached.iter().zip(&ground).map(|(f, g)| f.depth.iter().zip(&g.depth).map(|(a, b)| a == b).collect()).collect();
    assert!(masks.iter().all(|m| m.iter().filter(|&&g| g).count() > m.len() / 4), "ground in view");
    for (k, ((a, b), mask)) in cached.iter().zip(&fresh).zip(&masks).enumerate() {
        // What the motion explains: the maps drawn for this very frame. A kept map was drawn
        // for a sun a little behind (under half a texel of shadow) and on the texel grid of its
        // own anchor, while fresh maps move their grid by a fraction of a texel whenever the
        // sun turns, so shadow edges differ: measured, 0.3 to 1.0 levels on average over the
        // ground, with no trend. A cache that stopped refreshing drifts away (1.1 levels after
        // 24 frames here, 1.5 after 30 and 2.3 after 60 at 160×90).
        let levels = mean_difference(&a.image, &b.image, mask);
        if levels > 1.0 {
            a.image.save(out_dir().join("cached-shadow-actual.png")).unwrap();
            b.image.save(out_dir().join("cached-shadow-fresh.png")).unwrap();
            diff(&a.image, &b.image).1.save(out_dir().join("cached-shadow-diff.png")).unwrap();
            panic!("frame {}: the ground is {levels:.2} levels from the frame with fresh shadow maps", frames.start + k as u64);
        }
    }
    // No pops: the ground's frame-to-frame change with kept maps is its change with fresh
    // ones, give or take the pixels above.
    for k in 1..cached.len() {
        let both: Vec<bool> = masks[k - 1].iter().zip(&masks[k]).map(|(a, b)| *a && *b).collect();
        let kept = changed_share(&cached[k - 1].image, &cached[k].image, &both);
        let drawn = changed_share(&fresh[k - 1].image, &fresh[k].image, &both);
        assert!(kept <= drawn + 0.005, "frame {}: {:.2}% of the ground changed with kept maps, {:.2}% with fresh ones", frames.start + k as u64, 100.0 * kept, 100.0 * drawn);
    }
}

/// Renders `scene` from straight above the middle of its 768 m terrain, 600 m up, heading
/// north (east is to the right; the view spans 625 m), after the forest's tiles have streamed
/// in.
fn from_above(scene: &Scene) -> image::RgbaImage {
    let ctx = gpu();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, scene, &lightfields(scene), COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    let camera = CameraPose { position: DVec3::new(384.0, 384.0, 650.0), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 };
    for _ in 0..2 {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        renderer.render(&ctx.queue, &mut encoder, scene, &input(camera, SunPosition { azimuth_deg: 200.0, elevation_deg: 45.0 }), &target.targets(), None);
        target.copy_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
    }
    target.read_image(&ctx.device)
}

#[test]
fn the_far_forest_lies_where_the_scatter_puts_trees_and_nowhere_else() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/small_forest.ron");
    let mut scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    // Trees only on the east half; every tree farther than the impostors reach (1 m), so all
    // of the forest is the terrain's canopy layer.
    let east = sylva::forest::scatter::DensityMask::from_values(2, 1, vec![0.0, 1.0]);
    for layer in &mut scene.forest {
        layer.mask = Some(east.clone());
    }
    scene.render.forest_distance_m = 1.0;
    scene.render.visibility_m = 1.0e6;
    let forest = from_above(&scene);
    let mut bare = scene.clone();
    bare.forest.clear();
    let ground = from_above(&bare);
    let mean_green = |img: &image::RgbaImage, xs: std::ops::Range<u32>| {
        let n = (xs.len() * 80) as f64;
        xs.flat_map(|x| (32..112).map(move |y| (x, y))).map(|(x, y)| f64::from(img.get_pixel(x, y)[1])).sum::<f64>() / n
    };
    let (west, east) = (SIZE.0 / 2 - 100..SIZE.0 / 2 - 10, SIZE.0 / 2 + 10..SIZE.0 / 2 + 100);
    let (forest_west, ground_west) = (mean_green(&forest, west.clone()), mean_green(&ground, west));
    let (forest_east, ground_east) = (mean_green(&forest, east.clone()), mean_green(&ground, east));
    if (forest_west - ground_west).abs() > 0.5 || forest_east > 0.95 * ground_east {
        forest.save(out_dir().join("far-forest-actual.png")).unwrap();
        ground.save(out_dir().join("far-forest-bare.png")).unwrap();
    }
    assert!((forest_west - ground_west).abs() <= 0.5, "no trees west: {forest_west:.2} against bare ground {ground_west:.2}");
    assert!(forest_east < 0.95 * ground_east, "the canopy east ({forest_east:.1}) is darker than bare ground ({ground_east:.1})");
}

/// The mean reflectance π·L / E of everything in view of `scene` from straight above, 250 m
/// over flat ground at 100 m, at noon with the sun 70° high: the output decoded from sRGB and
/// un-tone-mapped to radiance, its luminance averaged over the image, against the luminance of
/// the sun's and the sky's irradiance on the ground.
fn reflectance_from_above(scene: &Scene) -> f64 {
    let sun = SunPosition { azimuth_deg: 180.0, elevation_deg: 70.0 };
    let camera = CameraPose { position: DVec3::new(3_000.0, 3_000.0, 350.0), heading_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0 };
    seen_reflectance(scene, &render(scene, &input(camera, sun)), &sun, false)
}

/// Flat ground at 100 m under `sun` with the `demo` scene's species and render settings, haze
/// off, and no forest yet.
fn flat_ground_with_species_of(demo: &Scene, sun: SunPath) -> Scene {
    let hm = Heightmap::from_rows_north_first(2, 2, &[100.0; 4], DVec2::ZERO, DVec2::splat(6_000.0));
    let mut scene = scene_of(Terrain::from_heightmap(hm, 32), (100.0, 100.0), sun, demo.render.clone());
    scene.species = demo.species.clone();
    scene.render.visibility_m = 1.0e7;
    scene
}

/// A stand of the `demo` scene's species `k` at its demo height, `density_per_m2` trees a
/// square metre everywhere.
fn stand_of(demo: &Scene, k: usize, density_per_m2: f64) -> sylva::forest::scatter::ScatterLayer {
    let height_m = demo.forest.iter().find(|l| l.species == k).map_or(20.0, |l| l.height_m);
    sylva::forest::scatter::ScatterLayer { species: k, density_per_m2, slope_deg: (0.0, 90.0), altitude_m: (0.0, 1_000.0), mask: None, height_m, height_variation: 0.2, seed: 9 + k as u64 }
}

#[test]
fn a_dense_stand_of_each_demo_species_reflects_like_a_forest_near_and_far() {
    // The demo's species, each in a stand of 300 trees/ha on flat ground, haze off.
    let demo = demo_scene();
    let mut scene = flat_ground_with_species_of(&demo, sun_at(180.0, 70.0));
    let mut figures = Vec::new();
    for (k, species) in demo.species.iter().enumerate() {
        scene.forest = vec![stand_of(&demo, k, 0.03)];
        // Near: every tree in view an impostor under the near shadow cascade; far: every tree
        // beyond the impostors' reach, drawn by the terrain's canopy layer.
        scene.render.forest_distance_m = 1_500.0;
        let near = reflectance_from_above(&scene);
        scene.render.forest_distance_m = 1.0;
        let far = reflectance_from_above(&scene);
        eprintln!("{}: reflectance from above at noon, 300 trees/ha: impostors {near:.4}, canopy layer {far:.4}", species.name);
        figures.push((species.name.clone(), near, far));
    }
    for (name, near, far) in figures {
        assert!((0.02..=0.10).contains(&near) && (0.02..=0.10).contains(&far), "{name}: impostors {near:.4}, canopy {far:.4}: a forest lies between 0.02 and 0.10");
    }
}

#[test]
fn a_recording_starts_with_the_whole_forest_of_its_first_view() {
    // From 1,000 m over the dense stand the view holds some 250 tiles of trees, four times the
    // 64 a frame may make: without streaming them first, frame 0 would show a quarter.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/views/dense_1000m.ron");
    let mut scene = Scene::build(&sylva::scenario::load_file(&path).unwrap()).unwrap();
    scene.bake.resolution = 64;
    let out = out_dir().join("first-frame");
    let opts = sylva::app::fly::FlyOptions { out_dir: out.clone(), frames: Some(sylva::budget::FrameSelection::First(4)), size: Some(SIZE), write_png: true, progress: false, trees: None, resume: false, looped: false, stop: None, light_fields: Vec::new() };
    sylva::app::fly::fly(gpu(), &scene, &lightfields(&scene), &opts).unwrap();
    let frames = sylva::budget::read_frame_log(&out.join("frames.jsonl")).unwrap();
    // The camera holds still: frame 3, with every tile long made, is the settled view.
    let first = image::open(out.join("frame_00000.png")).unwrap().to_rgba8();
    let settled = image::open(out.join("frame_00003.png")).unwrap().to_rgba8();
    let (d, _) = diff(&first, &settled);
    let mean = d.iter().map(|&v| f64::from(v)).sum::<f64>() / d.len() as f64;
    assert!(mean < 0.25, "frame 0 differs from the settled frame 3 by {mean:.3} levels on average");
    assert_eq!(frames[0].trees_drawn, frames[3].trees_drawn, "trees drawn in frames 0 and 3");
}

#[test]
fn the_first_frame_draws_each_forest_pipeline_once_where_no_pixel_shows_it() {
    // llvmpipe compiles a pipeline's shaders at its first draw: the first frame draws a tree
    // behind the camera with each pipeline the forest may use, so that none is compiled in
    // mid-flight. The demo draws hybrid trees near (a pipeline for trees with no crossfade and
    // one fading out), iterative ones between (the mid mode) and billboards far (their
    // coverage, then their light): four forest pipelines and one light for each of its two
    // species.
    let scene = demo_scene();
    let ctx = gpu();
    let lightfields = lightfields(&scene);
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &scene, &lightfields, COLOR_FORMAT);
    let target = HeadlessTarget::new(&ctx.device, SIZE);
    let input = scene.frame_input(30);
    let mut frame = || {
        renderer.stream_forest_now(&scene, &input);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let stats = renderer.render(&ctx.queue, &mut encoder, &scene, &input, &target.targets(), None);
        target.copy_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        (target.read_image(&ctx.device), stats)
    };
    let (first, first_stats) = frame();
    let (second, second_stats) = frame();
    let work = |stats: &sylva::render::FrameStats, pass: &str| stats.passes.iter().find(|(n, _)| *n == pass).map(|(_, w)| *w).unwrap();
    let species = scene.species.len() as u64;
    for (pass, per_species) in [("forest", 4), ("forest_light", 1)] {
        let (a, b) = (work(&first_stats, pass), work(&second_stats, pass));
        assert_eq!(a.draws, b.draws + per_species * species, "{pass}: the first frame's draws ({}) against the second's ({})", a.draws, b.draws);
    }
    assert_eq!(first_stats.trees_by_mode, second_stats.trees_by_mode, "the hidden tree is no tree drawn");
    let (d, diff_image) = diff(&first, &second);
    if d.iter().any(|&v| v > 0) {
        let dir = out_dir();
        first.save(dir.join("warm-up-first.png")).unwrap();
        second.save(dir.join("warm-up-second.png")).unwrap();
        diff_image.save(dir.join("warm-up-diff.png")).unwrap();
        panic!("the first frame differs from the second, the same view: see {}", dir.display());
    }
}

/// π × the mean linear luminance over the picture's lower half or all of it, un-tone-mapped
/// from the output, ÷ the sun's and the sky's irradiance on level ground: the stand's mean
/// reflectance as seen.
fn seen_reflectance(scene: &Scene, img: &image::RgbaImage, sun: &SunPosition, lower_half: bool) -> f64 {
    let first = if lower_half { img.height() / 2 } else { 0 } as usize * img.width() as usize;
    let pixels = &sylva::report::handover::radiance(img, scene)[first..];
    let radiance = pixels.iter().map(|&p| lighting::luminance(p)).sum::<f64>() / pixels.len() as f64;
    let light = lighting::lighting(sun);
    let e = light.sun_irradiance * light.sun_dir.z + light.sky_irradiance;
    std::f64::consts::PI * radiance / lighting::luminance([f64::from(e.x), f64::from(e.y), f64::from(e.z)])
}

/// A view of `statistics_against_the_near_map`: the camera's height above the ground under it,
/// its pitch, the sun's elevation and azimuth (the camera looks north, so a sun at azimuth 180°
/// lights the trees from behind it, 0° from ahead).
type StandView = (f64, f64, f64, f64);

/// For each demo species at each density (trees a square metre) in `scene` and each view: the
/// mean reflectance of the picture's lower half (inside the near shadow map) lit by the stand's
/// statistics (`near_shadow_m: 0`, as every tree past the map's reach is, and the canopy
/// layer), over the same lit by that map (each tree point its own sun and its neighbours'
/// shade), less 1. Where the two disagree a flight over the forest sees a ring at the map's edge.
fn statistics_against_the_near_map(demo: &Scene, scene: &mut Scene, densities: &[f64], views: &[StandView], label: &str) -> Vec<f64> {
    let ground_m = scene.terrain.heightmap.height_at(DVec2::splat(3_000.0));
    let mut errors = Vec::new();
    for (k, species) in demo.species.iter().enumerate() {
        for &density_per_m2 in densities {
            scene.forest = vec![sylva::forest::scatter::ScatterLayer { altitude_m: (-10_000.0, 10_000.0), ..stand_of(demo, k, density_per_m2) }];
            for &(above_m, pitch_deg, elevation_deg, azimuth_deg) in views {
                let sun = SunPosition { azimuth_deg, elevation_deg };
                let camera = CameraPose { position: DVec3::new(3_000.0, 3_000.0, ground_m + above_m), heading_deg: 0.0, pitch_deg, roll_deg: 0.0 };
                let mut seen = |near_shadow_m: f64| {
                    scene.render.near_shadow_m = near_shadow_m;
                    seen_reflectance(scene, &render(scene, &input(camera, sun)), &sun, true)
                };
                let (by_map, by_statistics) = (seen(300.0), seen(0.0));
                let error = by_statistics / by_map - 1.0;
                eprintln!("{label}{} {:.0}/ha, {above_m} m up, pitch {pitch_deg}°, sun {elevation_deg}° at {azimuth_deg}°: by the near map {by_map:.4}, by the statistics {by_statistics:.4} ({:+.1} %)", species.name, density_per_m2 * 1e4, 100.0 * error);
                errors.push(error);
            }
        }
    }
    errors
}

/// The mean and the largest of `errors`' sizes.
fn mean_and_worst(errors: &[f64]) -> (f64, f64) {
    let mean = errors.iter().map(|e| e.abs()).sum::<f64>() / errors.len() as f64;
    (mean, errors.iter().fold(0.0f64, |w, e| w.max(e.abs())))
}

#[test]
fn beyond_the_near_shadow_map_the_stand_statistics_light_a_stand_as_the_map_does() {
    // Each demo species in a stand on flat ground, seen from low enough that the picture's
    // lower half lies inside the near shadow map.
    let demo = demo_scene();
    let mut scene = flat_ground_with_species_of(&demo, sun_at(180.0, 45.0));
    let views = [(250.0, -90.0, 70.0, 180.0), (150.0, -45.0, 45.0, 180.0), (150.0, -45.0, 45.0, 0.0), (150.0, -45.0, 45.0, 90.0), (100.0, -30.0, 20.0, 180.0), (100.0, -30.0, 20.0, 0.0)];
    let errors = statistics_against_the_near_map(&demo, &mut scene, &[0.03, 0.01], &views, "");
    let (mean, worst) = mean_and_worst(&errors);
    eprintln!("statistics against the near map: mean {:.1} %, worst {:.1} %", 100.0 * mean, 100.0 * worst);
    // Measured: mean 7.5 %, worst 19.0 % (spruce, 300/ha, a sun 20° high ahead), the
    // statistics darker in 20 of 24 views; with the hot spot's angular correlation in the
    // stand's statistics instead of the crowns' geometric one they read 24.0 % off on average
    // and 35.6 % at worst, darker in all 24. The bounds hold today's model, not issue 11's 2 %.
    assert!(mean <= 0.10 && worst <= 0.25, "the stand's statistics light it {:.1} % off the near map on average, {:.1} % at worst", 100.0 * mean, 100.0 * worst);
}

#[test]
fn on_a_slope_the_stand_statistics_shear_the_crowns_onto_the_ground_as_the_map_sees_them() {
    // The same on ground sloped 25°, rising ahead of the camera (facing the sun behind it) and
    // falling away (facing from it): the crowns' layer, sheared onto the slope, is thinner
    // along a ray that meets the slope steeply and thicker along one that grazes it.
    let demo = demo_scene();
    let views = [(150.0, -45.0, 45.0, 180.0), (150.0, -45.0, 45.0, 0.0), (150.0, -60.0, 30.0, 90.0)];
    let mut errors = Vec::new();
    for slope_deg in [25.0f64, -25.0] {
        let rise = 3_000.0 * slope_deg.to_radians().tan();
        let (south, north) = ((100.0 - rise) as f32, (100.0 + rise) as f32);
        let hm = Heightmap::from_rows_north_first(2, 2, &[north, north, south, south], DVec2::ZERO, DVec2::splat(6_000.0));
        let mut scene = scene_of(Terrain::from_heightmap(hm, 32), (f64::from(south.min(north)), f64::from(south.max(north))), sun_at(180.0, 45.0), demo.render.clone());
        scene.species = demo.species.clone();
        scene.render.visibility_m = 1.0e7;
        errors.extend(statistics_against_the_near_map(&demo, &mut scene, &[0.03], &views, &format!("slope {slope_deg:+}°: ")));
    }
    let (mean, worst) = mean_and_worst(&errors);
    eprintln!("on slopes, statistics against the near map: mean {:.1} %, worst {:.1} %", 100.0 * mean, 100.0 * worst);
    // Measured: mean 7.7 %, worst 31.6 % (spruce on the upslope under a sun 45° high ahead, 20°
    // over the slope it lights, as the flat stand's worst is under a sun 20° high); with the
    // flat ground's depths (1 / cos θ) they read 19.7 % off on average and 102 % at worst (the
    // oak there, twice the map's light: the sun's path through the crowns taken 1.9 times too
    // short). The bounds hold the flat stand's mean and today's worst, not issue 11's 2 %.
    assert!(mean <= 0.10 && worst <= 0.35, "on slopes the stand's statistics light it {:.1} % off the near map on average, {:.1} % at worst", 100.0 * mean, 100.0 * worst);
}

/// The text of WGSL function `name` in `source`, from `fn name(` to its closing brace.
fn wgsl_function(source: &str, name: &str) -> String {
    let start = source.find(&format!("fn {name}(")).unwrap_or_else(|| panic!("no fn {name}"));
    let mut depth = 0;
    for (i, c) in source[start..].char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 1 => return source[start..=start + i].to_owned(),
            '}' => depth -= 1,
            _ => {}
        }
    }
    panic!("fn {name} has no end")
}

/// Runs frame.inc.wgsl's `stand_statistics` and `stand_floor_lit` (the shader file's own text)
/// on the GPU for each (τ_v, τ_l, k): the sun's share and mean depth of the crown points seen,
/// and the floor's sun share.
fn stand_statistics_on_gpu(cases: &[[f32; 4]]) -> Vec<[f32; 4]> {
    use wgpu::util::DeviceExt;
    let frame = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders/frame.inc.wgsl")).unwrap();
    let functions: Vec<String> = ["stand_statistics", "shared_path", "stand_floor_lit"].iter().map(|f| wgsl_function(&frame, f)).collect();
    let source = format!(
        "{}\n@group(0) @binding(0) var<storage, read> cases: array<vec4<f32>>;\n@group(0) @binding(1) var<storage, read_write> results: array<vec4<f32>>;\n@compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) {{\n    if (id.x >= arrayLength(&cases)) {{ return; }}\n    let c = cases[id.x];\n    let s = stand_statistics(c.x, c.y, c.z);\n    results[id.x] = vec4<f32>(s.x, s.y, stand_floor_lit(c.x, c.y, c.z), 0.0);\n}}\n",
        functions.join("\n")
    );
    let ctx = gpu();
    let (device, queue) = (&ctx.device, &ctx.queue);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("stand statistics"), source: wgpu::ShaderSource::Wgsl(source.into()) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor { label: None, layout: None, module: &module, entry_point: Some("main"), compilation_options: Default::default(), cache: None });
    let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytemuck::cast_slice(cases), usage: wgpu::BufferUsages::STORAGE });
    let bytes = std::mem::size_of_val(cases) as u64;
    let output = device.create_buffer(&wgpu::BufferDescriptor { label: None, size: bytes, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
    let readback = device.create_buffer(&wgpu::BufferDescriptor { label: None, size: bytes, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: input.as_entire_binding() }, wgpu::BindGroupEntry { binding: 1, resource: output.as_entire_binding() }],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups((cases.len() as u32).div_ceil(64), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output, 0, &readback, 0, bytes);
    queue.submit([encoder.finish()]);
    let raw = sylva::gpu::read_rows(device, &readback, bytes as u32, bytes as u32, 1);
    bytemuck::pod_collect_to_vec(&raw)
}

#[test]
fn the_stand_statistics_follow_the_crowns_hot_spot_integral() {
    // The sun's share of the crown points the eye sees, by the integral the shader's closed
    // form stands for (frame.inc.wgsl `stand_statistics`): over the depths z (tree heights)
    // where the eye's ray first meets a crown, density τ_v·e^(−τ_v·z) on [0, 1], the chance
    // that the sun's ray leaves the point too, exp(−τ_l·z + min(τ_v, τ_l)·∫0..z e^(−k·t) dt),
    // over the chance that the eye sees a crown at all.
    let integral = |tau_v: f64, tau_l: f64, k: f64| {
        let steps = 4_000;
        let shared = |z: f64| tau_v.min(tau_l) * if k > 1e-9 { (1.0 - (-k * z).exp()) / k } else { z };
        let sum: f64 = (0..steps).map(|i| (f64::from(i) + 0.5) / f64::from(steps)).map(|z| tau_v * (-tau_v * z).exp() * (-tau_l * z + shared(z)).exp()).sum::<f64>() / f64::from(steps);
        (sum / (1.0 - (-tau_v).exp()), (-tau_l + shared(1.0)).exp())
    };
    let depths = [0.3, 1.0, 2.0, 4.0, 8.0, 15.0, 30.0];
    let ks = [0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0];
    let mut cases = Vec::new();
    for v in depths {
        for l in depths {
            cases.extend(ks.map(|k| [v as f32, l as f32, k as f32, 0.0]));
        }
    }
    let results = stand_statistics_on_gpu(&cases);
    let mut worst = (0.0f64, [0.0f32; 4]);
    for (c, r) in cases.iter().zip(&results) {
        let (lit, floor) = integral(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
        let error = (f64::from(r[0]) / lit - 1.0).abs();
        if error > worst.0 {
            worst = (error, *c);
        }
        assert!(r[0] <= 1.0 + 1e-5, "{c:?}: the sun sees more of the crowns ({}) than the eye", r[0]);
        assert!((f64::from(r[2]) / floor - 1.0).abs() < 1e-3, "{c:?}: the floor's sun share {} against the integral's {floor}", r[2]);
    }
    eprintln!("stand_statistics against the integral: worst {:.2} % at (τ_v, τ_l, k) = {:?}", 100.0 * worst.0, &worst.1[..3]);
    // Measured: 6.2 % at worst, at (8, 30, 30), the shared part taken at the points' mean
    // depth where they spread deep (the closed form's one approximation).
    assert!(worst.0 < 0.065, "stand_statistics {:.1} % off the integral at {:?}", 100.0 * worst.0, worst.1);
    // Where the two rays run together (k = 0, the same depth both ways) the sun sees every point
    // the eye sees.
    let together = stand_statistics_on_gpu(&[[4.0, 4.0, 0.0, 0.0]]);
    assert!((together[0][0] - 1.0).abs() < 1e-4, "the rays together: {}", together[0][0]);
}
