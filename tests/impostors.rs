//! Light field impostors on the GPU (lavapipe here): the WGSL view weights against the CPU's,
//! every mode against the geometry render of the same tree at held-out directions, rotation,
//! and the numerically hard views. Thresholds are the values measured at 128×128 on lavapipe
//! with about 20% of margin, stated next to each.

use glam::DVec3;
use std::path::PathBuf;
use std::sync::OnceLock;
use sylva::camera::CameraPose;
use sylva::gpu::GpuContext;
use sylva::lightfield::{cook, BakeSettings, LightFieldBake, ViewLayout};
use sylva::render::FrameInput;
use sylva::report::bench::{bench_scene, view_from, Bench, Capture, SUN, TREE_HEIGHT_M};
use sylva::report::metrics::{compare, Metrics};
use sylva::scenario::{Crown, ImpostorParams, ProceduralTree, RenderDesc, TreeMode, UpAxis};
use sylva::scene::{Scene, Species};
use wgpu::util::DeviceExt;

const SIZE: u32 = 128;

fn gpu() -> &'static GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| sylva::gpu::create_headless(None).expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)"))
}

fn cache() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lightfields")
}

fn bunny() -> Species {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/bunny_public_domain.obj");
    let mut model = sylva::forest::obj::load_obj(&path, UpAxis::Y, glam::Vec3::new(0.55, 0.5, 0.45)).unwrap();
    sylva::forest::occlusion::compute_occlusion(&mut model);
    Species { name: "bunny".into(), model, companion_files: Vec::new() }
}

fn oak() -> Species {
    let mut model = sylva::forest::procedural::generate(&ProceduralTree { leaf_color: (0.10, 0.22, 0.05), ..ProceduralTree::new(Crown::Broadleaf, 11) });
    sylva::forest::occlusion::compute_occlusion(&mut model);
    Species { name: "oak".into(), model, companion_files: Vec::new() }
}

const BAKE: BakeSettings = BakeSettings { layout: ViewLayout::PAPER, resolution: 128, depth_bits: 16 };

struct Fixture {
    scene: Scene,
    bake: LightFieldBake,
}

fn fixture(species: Species) -> Fixture {
    let ctx = gpu();
    let (bake, _) = cook(&ctx.device, &ctx.queue, &species.name, &species.model, BAKE, Some(&cache()));
    // Each mode alone, with no mid mode between it and the far one (as the report measures).
    let render = RenderDesc { impostor: ImpostorParams { mid_below_px: 0.0, ..ImpostorParams::default() }, ..RenderDesc::default() };
    Fixture { scene: bench_scene(&species, BAKE, render), bake }
}

/// Renders the fixture's tree in `mode` from `input`.
fn render(f: &Fixture, mode: TreeMode, input: &FrameInput) -> Capture {
    let ctx = gpu();
    let mut bench = Bench::new(ctx, SIZE);
    let mut renderer = bench.renderer(&f.scene, std::slice::from_ref(&f.bake));
    renderer.set_tree_mode(&ctx.device, mode);
    bench.capture(&mut renderer, &f.scene, input, 1)
}

fn radius_m(f: &Fixture) -> f64 {
    f64::from(f.scene.species[0].model.bounds().radius) * TREE_HEIGHT_M
}

fn save_on_failure(name: &str, c: &Capture) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("impostors");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("{name}-actual.png"));
    c.image.save(&file).unwrap();
    file.display().to_string()
}

/// Mean metrics of `mode` against geometry over the report's quick held-out directions (a
/// lattice triangle centroid, a random direction, a low one).
fn measure(f: &Fixture, mode: TreeMode) -> Metrics {
    let all: Vec<Metrics> = sylva::report::directions(true)
        .iter()
        .map(|(_, d)| {
            let input = view_from(&f.scene, *d);
            compare(&render(f, TreeMode::Geometry, &input), &render(f, mode, &input), radius_m(f))
        })
        .collect();
    sylva::report::metrics::mean(&all)
}

fn check(name: &str, m: Metrics, max_rmse: f64, min_iou: f64, max_depth: f64) {
    assert!(m.rmse <= max_rmse && m.iou >= min_iou && m.depth_err <= max_depth, "{name}: {m:?} (limits RMSE ≤ {max_rmse}, IoU ≥ {min_iou}, depth ≤ {max_depth})");
}

#[test]
fn bunny_impostors_match_the_mesh_at_held_out_directions() {
    let f = fixture(bunny());
    // Measured (lavapipe, 128 px), RMSE / IoU / depth error: billboard 67.4 / 0.842 / 0.233,
    // iterative 47.2 / 0.924 / 0.018, raycast 31.3 / 0.969 / 0.008, hybrid 31.0 / 0.970 / 0.015.
    check("billboard", measure(&f, TreeMode::Billboard), 81.0, 0.78, 0.35);
    check("iterative", measure(&f, TreeMode::Iterative), 57.0, 0.89, 0.04);
    check("raycast", measure(&f, TreeMode::Raycast), 38.0, 0.95, 0.02);
    check("hybrid", measure(&f, TreeMode::Hybrid), 38.0, 0.95, 0.025);
}

#[test]
fn procedural_tree_impostors_match_the_mesh_at_held_out_directions() {
    let f = fixture(oak());
    // Measured (lavapipe, 128 px), RMSE / IoU / depth error: billboard 53.0 / 0.676 / 0.275,
    // iterative 45.6 / 0.761 / 0.123, raycast 43.4 / 0.789 / 0.093, hybrid 44.3 / 0.788 / 0.135.
    check("billboard", measure(&f, TreeMode::Billboard), 64.0, 0.60, 0.4);
    check("iterative", measure(&f, TreeMode::Iterative), 55.0, 0.70, 0.2);
    check("raycast", measure(&f, TreeMode::Raycast), 52.0, 0.73, 0.15);
    check("hybrid", measure(&f, TreeMode::Hybrid), 53.0, 0.73, 0.2);
}

#[test]
fn each_tree_turns_about_its_own_vertical_axis() {
    let mut f = fixture(bunny());
    let input = view_from(&f.scene, DVec3::new(1.0, -0.3, 0.4));
    let straight = render(&f, TreeMode::Geometry, &input);
    f.scene.trees[0].yaw_deg = 90.0;
    let turned = render(&f, TreeMode::Geometry, &input);
    let turned_impostor = render(&f, TreeMode::Hybrid, &input);
    assert!(compare(&straight, &turned, radius_m(&f)).iou < 0.8, "turning the mesh changes its silhouette");
    let m = compare(&turned, &turned_impostor, radius_m(&f));
    assert!(m.iou > 0.9, "the impostor turns with the mesh: {m:?}");
}

/// A view of the fixture from `direction` at `distance` bounding radii.
fn view_at(f: &Fixture, direction: DVec3, distance: f64, fov_deg: f64) -> FrameInput {
    let b = f.scene.species[0].model.bounds();
    let centre = b.center.as_dvec3() * TREE_HEIGHT_M;
    let eye = centre + direction.normalize() * radius_m(f) * distance;
    FrameInput { camera: CameraPose::looking_at(eye, centre), fov_y_deg: fov_deg, sim_time_s: 0.0, sun: SUN }
}

fn covered(c: &Capture) -> usize {
    c.image.pixels().filter(|p| p[3] > 0).count()
}

fn black_speckles(c: &Capture) -> usize {
    c.image.pixels().filter(|p| p[3] > 0 && p[0] == 0 && p[1] == 0 && p[2] == 0).count()
}

/// The numerically hard views. No mode may produce a NaN (which lands as a black pixel) or
/// an infinite error; each reconstruction must keep the silhouette IoU against the mesh above
/// a floor set from the values measured on lavapipe (in the comments) with margin. Ray
/// casting holds everywhere; the iterative methods are known to lose thin and near parts
/// seen from close by (Todt's ghosting), which the floors state rather than hide.
#[test]
fn hard_views_stay_finite_and_close_to_the_mesh() {
    let f = fixture(bunny());
    // (name, view, IoU floors for ray casting, hybrid and iterative), each under the value
    // measured on lavapipe at 128 px (in the comment).
    let cases: [(&str, FrameInput, [f64; 3]); 6] = [
        // measured: raycast 0.948, hybrid 0.951, iterative 0.817
        ("zenith", view_at(&f, DVec3::Z, 2.5, 50.0), [0.90, 0.90, 0.75]),
        // measured: raycast 0.969, hybrid 0.967, iterative 0.936
        ("horizon", view_at(&f, DVec3::new(0.3, 1.0, 0.0), 2.5, 50.0), [0.92, 0.92, 0.88]),
        // measured: raycast 0.851, hybrid 0.846, iterative 0.595
        ("eye below the tree's horizon", view_at(&f, DVec3::new(1.0, 0.2, -0.6), 2.5, 50.0), [0.80, 0.80, 0.54]),
        // measured: raycast 0.844, hybrid 0.831, iterative 0.423
        ("grazing the bounding sphere", view_at(&f, DVec3::new(-0.4, 1.0, 0.2), 1.02, 120.0), [0.80, 0.78, 0.38]),
        // measured: raycast 0.970, hybrid 0.969, iterative 0.475
        ("eye inside the bounding sphere", view_at(&f, DVec3::new(1.0, 0.5, 0.3), 0.8, 120.0), [0.92, 0.92, 0.42]),
        // checked by coverage instead: the tree is 2-3 pixels tall
        ("a few pixels tall", view_at(&f, DVec3::new(1.0, 1.0, 0.5), 120.0, 50.0), [0.0, 0.0, 0.0]),
    ];
    for (name, input, floors) in cases {
        let geometry = render(&f, TreeMode::Geometry, &input);
        for mode in [TreeMode::Billboard, TreeMode::Iterative, TreeMode::Raycast, TreeMode::Hybrid] {
            let c = render(&f, mode, &input);
            let label = format!("{name} {}", mode.name());
            assert_eq!(black_speckles(&c), 0, "{label}: black (NaN) pixels, see {}", save_on_failure(&label, &c));
            let m = compare(&geometry, &c, radius_m(&f));
            assert!(m.rmse.is_finite() && m.depth_err.is_finite(), "{label}: {m:?}");
            let floor = match mode {
                TreeMode::Raycast => floors[0],
                TreeMode::Hybrid => floors[1],
                TreeMode::Iterative => floors[2],
                _ => 0.0,
            };
            assert!(m.iou >= floor, "{label}: {m:?} below IoU {floor}, see {}", save_on_failure(&label, &c));
            if name == "a few pixels tall" {
                // A tree 2-3 pixels tall keeps its coverage within a factor of three.
                let (g, i) = (covered(&geometry).max(1) as f64, covered(&c) as f64);
                assert!(i >= g / 3.0 && i <= g * 3.0 + 2.0, "{label}: {i} pixels against {g}, see {}", save_on_failure(&label, &c));
            }
        }
    }
}

#[test]
fn wgsl_view_weights_agree_with_the_cpu() {
    let ctx = gpu();
    let layout = ViewLayout::PAPER;
    let mut dirs: Vec<DVec3> = vec![DVec3::Z, DVec3::X, DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.5, 0.5, -0.7), DVec3::new(0.0, 0.0, -1.0)];
    dirs.extend((0..layout.count()).map(|v| layout.direction(v)));
    dirs.extend(layout.triangle_midpoints());
    for k in 0..500 {
        let (a, b) = (k as f64 * 2.399_963, (k as f64 * 0.618_034).fract());
        dirs.push(DVec3::new(a.cos() * (1.0 - b * b).sqrt(), a.sin() * (1.0 - b * b).sqrt(), b * 2.0 - 1.0));
    }
    let shader = format!(
        "{}\n@group(0) @binding(0) var<storage, read> dirs: array<vec4<f32>>;\n@group(0) @binding(1) var<storage, read_write> out: array<vec4<f32>>;\n@compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) {{\n  if (id.x >= arrayLength(&dirs)) {{ return; }}\n  let w = view_weights({}u, dirs[id.x].xyz);\n  out[2u * id.x] = vec4<f32>(vec3<f32>(w.views), 0.0);\n  out[2u * id.x + 1u] = vec4<f32>(w.weights, 0.0);\n}}\n",
        sylva::render::views_include(),
        layout.n
    );
    let device = &ctx.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("views test"), source: wgpu::ShaderSource::Wgsl(shader.into()) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("views test"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input: Vec<[f32; 4]> = dirs.iter().map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0]).collect();
    let dirs_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytemuck::cast_slice(&input), usage: wgpu::BufferUsages::STORAGE });
    let bytes = (input.len() * 32) as u64;
    let out = device.create_buffer(&wgpu::BufferDescriptor { label: None, size: bytes, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
    let back = device.create_buffer(&wgpu::BufferDescriptor { label: None, size: bytes, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: dirs_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: out.as_entire_binding() },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups((input.len() as u32).div_ceil(64), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&out, 0, &back, 0, bytes);
    ctx.queue.submit([encoder.finish()]);
    let raw = sylva::gpu::read_rows(device, &back, bytes as u32, bytes as u32, 1);
    let gpu: &[[f32; 4]] = bytemuck::cast_slice(&raw);
    let point = |views: [u32; 3], weights: [f64; 3]| -> glam::DVec2 {
        views.iter().zip(weights).map(|(&v, w)| {
            let (i, j) = layout.lattice(v);
            glam::DVec2::new(f64::from(i), f64::from(j)) * w
        }).sum()
    };
    for (k, d) in dirs.iter().enumerate() {
        let cpu = layout.weights(*d);
        let (gv, gw) = (gpu[2 * k], gpu[2 * k + 1]);
        let views = [gv[0] as u32, gv[1] as u32, gv[2] as u32];
        let weights = [f64::from(gw[0]), f64::from(gw[1]), f64::from(gw[2])];
        assert!(views.iter().all(|&v| v < layout.count()), "{d}: GPU views {views:?}");
        assert!(weights.iter().all(|&w| w >= -1e-6) && (weights.iter().sum::<f64>() - 1.0).abs() < 1e-5, "{d}: GPU weights {weights:?}");
        // The same interpolated lattice point (indices may differ on a triangle edge, where the
        // weight of the differing view is zero).
        let (p_cpu, p_gpu) = (point(cpu.views, cpu.weights), point(views, weights));
        assert!((p_cpu - p_gpu).length() < 1e-3, "{d}: CPU {cpu:?} GPU {views:?} {weights:?}");
    }
}

/// Renders the fixture with a given far distance for the near/far crossfade.
fn render_with_far(f: &Fixture, far_distance_m: f64, input: &FrameInput) -> Capture {
    render_with_switch(f, far_distance_m, 0.0, input)
}

/// Renders the fixture with a far distance and a screen size for the near/far switch (no mid
/// mode).
fn render_with_switch(f: &Fixture, far_distance_m: f64, far_below_px: f64, input: &FrameInput) -> Capture {
    render_with_switches(f, far_distance_m, far_below_px, 0.0, input)
}

/// Renders the fixture in the hybrid mode with the far switch and the mid mode's screen size
/// (iterative between the two).
fn render_with_switches(f: &Fixture, far_distance_m: f64, far_below_px: f64, mid_below_px: f64, input: &FrameInput) -> Capture {
    let ctx = gpu();
    let mut bench = Bench::new(ctx, SIZE);
    let mut renderer = bench.renderer(&f.scene, std::slice::from_ref(&f.bake));
    let impostor = ImpostorParams {
        far_distance_m,
        far_below_px,
        far_mode: TreeMode::Billboard,
        mid_below_px,
        mid_mode: TreeMode::Iterative,
        ..Default::default()
    };
    renderer.set_settings(&ctx.device, RenderDesc { trees: TreeMode::Hybrid, impostor, ..RenderDesc::default() });
    bench.capture(&mut renderer, &f.scene, input, 1)
}

/// Of the pixels of `mixed` that `counted` (given the pixels of `mixed`, `a` and `b`) keeps:
/// how many equal `a`'s, how many `b`'s (and not `a`'s), and how many neither.
fn sources(mixed: &Capture, a: &Capture, b: &Capture, counted: impl Fn(&image::Rgba<u8>, &image::Rgba<u8>, &image::Rgba<u8>) -> bool) -> (usize, usize, usize) {
    let (mut from_a, mut from_b, mut other) = (0, 0, 0);
    for ((m, pa), pb) in mixed.image.pixels().zip(a.image.pixels()).zip(b.image.pixels()) {
        if !counted(m, pa, pb) {
            continue;
        }
        match (m == pa, m == pb) {
            (true, _) => from_a += 1,
            (false, true) => from_b += 1,
            _ => other += 1,
        }
    }
    (from_a, from_b, other)
}

#[test]
fn distant_trees_crossfade_to_billboards_without_popping() {
    let f = fixture(bunny());
    let input = view_from(&f.scene, DVec3::new(0.6, -0.8, 0.5));
    let distance = input.camera.position.distance(f.scene.species[0].model.bounds().center.as_dvec3() * TREE_HEIGHT_M);
    let (hybrid, billboard) = (render(&f, TreeMode::Hybrid, &input), render(&f, TreeMode::Billboard, &input));
    // Before the band the near mode draws alone, after it the far mode does. Past the band the
    // far mode draws each tree on a camera-facing card instead of the cube the billboard mode
    // uses up close, and lights it deferred, at the point its depth holds: the same rays and
    // lighting but for the last bits, so a few pixels differ by one level (and a silhouette
    // pixel whose interpolated ray differs in its last bit may flip the coverage test). None
    // is the near mode's. How many round the other way depends on the CPU llvmpipe compiles
    // for, not on the picture: 12 of 3,885 on an AMD EPYC, 23 on an Intel Xeon (every one a
    // single level in a single channel) while a billboard was lit at its plane; lit at the
    // surface its view saw, which the sun's path is then read at, 39 on the EPYC, again every
    // one a single level in a single channel. So the count is bounded at 2 in 100, and what
    // differs by more at 1 in 1,000.
    assert!(render_with_far(&f, distance * 2.0, &input).image == hybrid.image);
    let far_only = render_with_far(&f, distance * 0.5, &input);
    let covered = billboard.image.pixels().filter(|p| p[3] > 0).count();
    let differing: Vec<_> =
        far_only.image.pixels().zip(billboard.image.pixels()).zip(hybrid.image.pixels()).filter(|((m, b), _)| m != b).collect();
    eprintln!("past the band: {} of {covered} covered pixels differ from the billboard mode's", differing.len());
    assert!(differing.len() * 50 <= covered, "{} of {covered} pixels differ from the billboard mode's", differing.len());
    let off_by_one = |m: &image::Rgba<u8>, b: &image::Rgba<u8>| m[3] == b[3] && (0..3).all(|c| m[c].abs_diff(b[c]) <= 1);
    let flipped = differing.iter().filter(|((m, b), _)| !off_by_one(m, b)).count();
    assert!(flipped * 1000 <= covered, "{flipped} of {covered} pixels differ by more than a level");
    // Lit at the surface their views saw, billboards come within a level of the near mode at
    // some pixels; where the two modes differ by more, a pixel past the band is never the
    // near mode's.
    assert!(differing.iter().filter(|((_, b), h)| !off_by_one(b, h)).all(|((m, _), h)| m != h), "a pixel past the band is the near mode's");
    // Halfway through the band (it spans 0.8–1.0 of the far distance) each pixel comes from one
    // of the two, about half from each: no tree appears or vanishes at once.
    let mid = render_with_far(&f, distance / 0.9, &input);
    let (from_near, from_far, other) = sources(&mid, &hybrid, &billboard, |m, _, _| m[3] > 0);
    let total = (from_near + from_far + other) as f64;
    assert!(from_near as f64 > 0.3 * total && from_far as f64 > 0.3 * total, "near {from_near}, far {from_far}, neither {other}");
}

#[test]
fn trees_small_on_screen_switch_to_billboards_however_near() {
    let f = fixture(bunny());
    let input = view_from(&f.scene, DVec3::new(0.6, -0.8, 0.5));
    let spans = sylva::report::bench::sphere_span_px(SIZE);
    let hybrid = render(&f, TreeMode::Hybrid, &input);
    let far_cards = render_with_far(&f, 1.0, &input);
    assert!(far_cards.image != hybrid.image, "the far cards differ from the near mode");
    // The far distance alone would keep the tree near; the size rule switches it when its
    // sphere is smaller than the threshold, and not when it is larger.
    let far = 1.0e5;
    assert!(render_with_switch(&f, far, 0.5 * spans, &input).image == hybrid.image, "larger than the threshold: the near mode");
    assert!(render_with_switch(&f, far, 1.5 * spans, &input).image == far_cards.image, "smaller than the threshold: the far mode");
    assert!(render_with_switch(&f, far, 0.0, &input).image == hybrid.image, "0 turns the size rule off");
}

#[test]
fn trees_of_middling_size_take_the_mid_mode_with_a_crossfade() {
    let f = fixture(bunny());
    let input = view_from(&f.scene, DVec3::new(0.6, -0.8, 0.5));
    let spans = sylva::report::bench::sphere_span_px(SIZE);
    let (hybrid, iterative) = (render(&f, TreeMode::Hybrid, &input), render(&f, TreeMode::Iterative, &input));
    assert!(hybrid.image != iterative.image, "the two modes differ on this tree");
    // Far switch out of reach: the mid size alone decides between the main and the mid mode.
    let far = 1.0e5;
    assert!(render_with_switches(&f, far, 0.0, 0.5 * spans, &input).image == hybrid.image, "larger than the mid size: the main mode");
    assert!(render_with_switches(&f, far, 0.0, 1.5 * spans, &input).image == iterative.image, "smaller: the mid mode");
    assert!(render_with_switches(&f, far, 0.0, 0.0, &input).image == hybrid.image, "0 turns the mid mode off");
    // Smaller than the far size too: the far mode, not the mid one.
    assert!(render_with_switches(&f, far, 1.5 * spans, 3.0 * spans, &input).image == render_with_switch(&f, far, 1.5 * spans, &input).image);
    // Halfway through the mid band (0.8–1.0 of the distance where the sphere spans the mid
    // size: here at 0.9 of it) each pixel comes from one of the two modes, about half from each.
    let band = render_with_switches(&f, far, 0.0, 0.9 * spans, &input);
    // Pixels both modes cover, differently (where one alone covers, the other's share would
    // show as background).
    let (from_main, from_mid, other) = sources(&band, &hybrid, &iterative, |_, h, i| h[3] > 0 && i[3] > 0 && h != i);
    let total = (from_main + from_mid + other) as f64;
    eprintln!("mid band: {from_main} pixels from the main mode, {from_mid} from the mid mode, {other} from neither");
    assert!(from_main as f64 > 0.3 * total && from_mid as f64 > 0.3 * total, "main {from_main}, mid {from_mid}, neither {other}");
}

fn mean_luma(c: &Capture) -> f64 {
    let covered: Vec<f64> = c.image.pixels().filter(|p| p[3] > 0).map(|p| f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])).collect();
    covered.iter().sum::<f64>() / covered.len().max(1) as f64
}

#[test]
fn trees_are_lit_through_their_crowns_with_a_hot_spot_and_their_neighbours_shade_them() {
    let mut f = fixture(oak());
    // SUN is at azimuth 225°, elevation 50°: look with it behind the camera, then against it.
    let towards_sun = SUN.direction();
    let with_sun_behind = render(&f, TreeMode::Hybrid, &view_from(&f.scene, towards_sun));
    let against_sun = render(&f, TreeMode::Hybrid, &view_from(&f.scene, DVec3::new(-towards_sun.x, -towards_sun.y, towards_sun.z)));
    let (lit, dark) = (mean_luma(&with_sun_behind), mean_luma(&against_sun));
    // Measured on lavapipe: 305 against 235 (1.30×).
    assert!(lit > 1.15 * dark, "the sunlit side with the hot spot ({lit:.0}) is brighter than the far side ({dark:.0})");
    // The same tree with neighbours 3 m apart sees less sky below its top, and less sun, seen
    // from 30° above the horizon. Measured: 202 against 218 (0.925). From 16° up it reads 206
    // against 213 (0.969): so low the eye sees only the stand's top few metres, which the sun
    // reaches through the gaps the eye looks down (the crowns' hot spot in
    // `stand_statistics`); before that, the statistics shaded them through half the
    // neighbours' depth and 16° read under 0.95.
    let side = view_from(&f.scene, DVec3::new(1.0, 0.2, 0.6));
    let alone = mean_luma(&render(&f, TreeMode::Hybrid, &side));
    f.scene.trees[0].spacing_m = 3.0;
    let in_forest = mean_luma(&render(&f, TreeMode::Hybrid, &side));
    assert!(in_forest < 0.95 * alone, "in a dense forest ({in_forest:.0}) darker than alone ({alone:.0})");
}

/// A tree of two materials, written as an OBJ, its MTL and three PNGs: a trunk of brown bark
/// (`map_Kd bark.png`) and two crossed leaf cards of green leaves (`map_Kd leaves.png`) cut
/// out by a checker mask (`map_d leaves_mask.png`, 2×2-texel squares).
fn two_material_tree() -> Species {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("two_material_tree");
    std::fs::create_dir_all(&dir).unwrap();
    image::RgbaImage::from_pixel(8, 8, image::Rgba([150, 95, 50, 255])).save(dir.join("bark.png")).unwrap();
    image::RgbaImage::from_pixel(8, 8, image::Rgba([45, 160, 35, 255])).save(dir.join("leaves.png")).unwrap();
    image::GrayImage::from_fn(8, 8, |x, y| image::Luma([if (x / 2 + y / 2) % 2 == 0 { 255 } else { 0 }])).save(dir.join("leaves_mask.png")).unwrap();
    std::fs::write(dir.join("tree.mtl"), "newmtl bark\nKd 1 1 1\nmap_Kd bark.png\nnewmtl leaves\nKd 1 1 1\nmap_Kd leaves.png\nmap_d leaves_mask.png\n").unwrap();
    let mut obj = String::from("mtllib tree.mtl\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n");
    let quad = |obj: &mut String, corners: [[f32; 3]; 4], first: usize| {
        for c in corners {
            obj.push_str(&format!("v {} {} {}\n", c[0], c[1], c[2]));
        }
        let v = |k: usize| first + k;
        obj.push_str(&format!("f {}/1 {}/2 {}/3\nf {}/1 {}/3 {}/4\n", v(0), v(1), v(2), v(0), v(2), v(3)));
    };
    obj.push_str("usemtl bark\n");
    // The trunk: four sides of a 0.12-wide box, 0.6 tall.
    let (w, h) = (0.06, 0.6);
    let sides = [[[-w, -w], [w, -w]], [[w, -w], [w, w]], [[w, w], [-w, w]], [[-w, w], [-w, -w]]];
    for (k, [a, b]) in sides.iter().enumerate() {
        quad(&mut obj, [[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], h], [a[0], a[1], h]], 1 + 4 * k);
    }
    obj.push_str("usemtl leaves\n");
    quad(&mut obj, [[-0.4, 0.0, 0.45], [0.4, 0.0, 0.45], [0.4, 0.0, 1.0], [-0.4, 0.0, 1.0]], 17);
    quad(&mut obj, [[0.0, -0.4, 0.45], [0.0, 0.4, 0.45], [0.0, 0.4, 1.0], [0.0, -0.4, 1.0]], 21);
    std::fs::write(dir.join("tree.obj"), obj).unwrap();
    let mut model = sylva::forest::obj::load_obj(&dir.join("tree.obj"), UpAxis::Z, glam::Vec3::ONE).unwrap();
    sylva::forest::occlusion::compute_occlusion(&mut model);
    Species { name: "two-material".into(), model, companion_files: Vec::new() }
}

/// Pixels whose colour is bark (red over green) and leaves (green over red).
fn bark_and_leaves(c: &Capture) -> (usize, usize) {
    let (r, g) = (|p: &image::Rgba<u8>| f32::from(p[0]), |p: &image::Rgba<u8>| f32::from(p[1]));
    let bark = c.image.pixels().filter(|p| r(p) > 1.25 * g(p) && r(p) > 20.0).count();
    let leaves = c.image.pixels().filter(|p| g(p) > 1.6 * r(p) && g(p) > 20.0).count();
    (bark, leaves)
}

/// Bark and leaves each keep their own texture, in the mesh and in its impostor, and the
/// leaves' map_d cuts them out. With one texture for both materials, as before (the file's
/// first, the bark's), the leaves drew brown and whole: no pixel was leaves.
#[test]
fn a_two_material_tree_renders_its_bark_and_leaves_in_their_own_colours() {
    let f = fixture(two_material_tree());
    let input = view_from(&f.scene, DVec3::new(1.0, -0.35, 0.2));
    let mesh = render(&f, TreeMode::Geometry, &input);
    let impostor = render(&f, TreeMode::Hybrid, &input);
    let (mesh_bark, mesh_leaves) = bark_and_leaves(&mesh);
    let (imp_bark, imp_leaves) = bark_and_leaves(&impostor);
    let m = compare(&mesh, &impostor, radius_m(&f));
    eprintln!("bark / leaf pixels: mesh {mesh_bark} / {mesh_leaves}, hybrid {imp_bark} / {imp_leaves}; covered {}; {m:?}", covered(&mesh));
    let files = format!("{}, {}", save_on_failure("two-material-mesh", &mesh), save_on_failure("two-material-hybrid", &impostor));
    assert!(mesh_bark > 30 && mesh_leaves > 300, "the mesh: {mesh_bark} bark, {mesh_leaves} leaf pixels ({files})");
    assert!(imp_bark as f64 > 0.5 * mesh_bark as f64 && imp_leaves as f64 > 0.7 * mesh_leaves as f64, "the impostor: {imp_bark} bark, {imp_leaves} leaf pixels ({files})");
    // The checker mask takes half of each card: the leaves cover about half the pixels that
    // two whole cards of the same size would.
    let leaf_texels = f.scene.species[0].model.texture.pixels().filter(|p| p[1] > 100 && p[0] < 100).collect::<Vec<_>>();
    let cut = leaf_texels.iter().filter(|p| p[3] == 0).count() as f64 / leaf_texels.len() as f64;
    assert!((0.4..0.6).contains(&cut), "map_d cuts out {cut} of the leaves' texels");
    assert!(m.iou > 0.7, "{m:?} ({files})");
}

/// The far-field statistics that a species drawn as geometry takes from its mesh's views,
/// rasterised on the CPU with no light field baked (`FarField::from_mesh`), against those of
/// its bake: the same 181 views at the same resolution, so they differ only by the texture's
/// filtering (nearest against bilinear), the bake's 8-bit colour and how each rasteriser
/// rounds a triangle's edge. Measured: silhouette areas within 0.03 % (oak) and 0.01 %
/// (two-material tree), albedo within 0.0002 and δ within 0.0003; held to 0.2 %, 0.001, 0.001.
/// In the 41 views of a mesh of a million triangles or more, each zenith bin's area lies
/// within 3.0 % (oak) and 13.8 % (the two cards' tree, whose area changes sharply with the
/// zenith) of the largest bin, the fitted quadratic within 3.0 and 4.1 %, albedo within 0.0022
/// and δ within 0.0073; held to 17 %, 5 %, 0.003 and 0.01.
#[test]
fn far_field_statistics_from_the_mesh_match_the_bakes() {
    use sylva::lightfield::far_field::FarField;
    for species in [oak(), two_material_tree()] {
        let name = species.name.clone();
        let f = fixture(species);
        let baked = FarField::from_bake(&f.bake);
        let meshed = FarField::from_mesh(&f.scene.species[0].model, BAKE.layout, BAKE.resolution);
        let area = baked.area_by_zenith.iter().zip(meshed.area_by_zenith).map(|(b, m)| (m / b - 1.0).abs()).fold(0.0f32, f32::max);
        let albedo = baked.albedo.iter().zip(meshed.albedo).map(|(b, m)| (m - b).abs()).fold(0.0f32, f32::max);
        let occlusion = (meshed.occlusion - baked.occlusion).abs();
        eprintln!("{name}: areas within {:.2} %, albedo {albedo:.4}, δ {occlusion:.4}\n  baked {baked:?}\n  meshed {meshed:?}", 100.0 * area);
        assert_eq!(meshed.radius, baked.radius, "{name}");
        // The 41 views a mesh of a million triangles or more gets (`statistics_layout`): each
        // bin's area against the largest, the fit's coefficients, albedo and δ.
        let coarse = FarField::from_mesh(&f.scene.species[0].model, ViewLayout { n: 4 }, BAKE.resolution);
        let largest = baked.area_by_zenith.iter().fold(0.0f32, |m, &a| m.max(a));
        let coarse_area = baked.area_by_zenith.iter().zip(coarse.area_by_zenith).map(|(b, m)| (m - b).abs() / largest).fold(0.0f32, f32::max);
        let coarse_fit = baked.area_fit().iter().zip(coarse.area_fit()).map(|(b, m)| (m - b).abs() / largest).fold(0.0f32, f32::max);
        let coarse_albedo = baked.albedo.iter().zip(coarse.albedo).map(|(b, m)| (m - b).abs()).fold(0.0f32, f32::max);
        let coarse_occlusion = (coarse.occlusion - baked.occlusion).abs();
        eprintln!("{name}, 41 views: areas within {:.2} % of the largest, fit {:.2} %, albedo {coarse_albedo:.4}, δ {coarse_occlusion:.4}", 100.0 * coarse_area, 100.0 * coarse_fit);
        assert!(coarse_area < 0.17 && coarse_fit < 0.05 && coarse_albedo < 0.003 && coarse_occlusion < 0.01, "{name}, 41 views: {coarse:?}");
        assert!(area < 0.002 && albedo < 0.001 && occlusion < 0.001, "{name}: areas {area}, albedo {albedo}, δ {occlusion}\n  baked {baked:?}\n  meshed {meshed:?}");
    }
}
