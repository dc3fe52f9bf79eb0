//! Hot reload on the GPU: a scene brought up to date by a reload draws exactly what a scene
//! built from scratch draws, and shaders that fail validation leave the old pipelines in place.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use sylva::app::headless::COLOR_FORMAT;
use sylva::app::live::LiveScene;
use sylva::app::watch::render_preview;
use sylva::gpu::GpuContext;
use sylva::render::{Renderer, ShaderSet};

const SIZE: (u32, u32) = (128, 64);

fn gpu() -> &'static GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| sylva::gpu::create_headless(None).expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)"))
}

fn cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("lightfields")
}

/// A scratch copy of tests/scenarios/watch.ron with its heightmap.
fn scratch_scene(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("reload_gpu-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    write_ground(&dir.join("ground.png"), 1.0);
    let scenario = dir.join("scene.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/watch.ron"), &scenario).unwrap();
    scenario
}

fn write_ground(path: &Path, rise: f64) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(33, 33, |x, y| image::Luma([(65535.0 * rise * f64::from(x + y) / 64.0) as u16]))
        .save(path)
        .unwrap();
}

fn fresh_render(scenario: &Path) -> image::RgbaImage {
    let ctx = gpu();
    let live = LiveScene::load(ctx, scenario, Some(cache())).unwrap();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    render_preview(ctx, &mut renderer, &live.scene, SIZE, 0)
}

fn save_on_failure(name: &str, img: &image::RgbaImage) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reload_gpu");
    std::fs::create_dir_all(&dir).unwrap();
    img.save(dir.join(format!("{name}-actual.png"))).unwrap();
}

#[test]
fn each_kind_of_reload_draws_what_a_fresh_build_draws() {
    let ctx = gpu();
    let scenario = scratch_scene("equal");
    let mut live = LiveScene::load(ctx, &scenario, Some(cache())).unwrap();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    let first = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    let edits: [(&str, &str, &str, &[&str]); 4] = [
        ("sun", "09:00:00Z", "15:00:00Z", &["uniforms"]),
        ("density", "density_per_ha: 6.0", "density_per_ha: 15.0", &["scatter"]),
        ("species", "seed: 11", "seed: 5", &["bake oak"]),
        ("render", "size: (128, 64)", "size: (128, 64), exposure: 1.4", &["uniforms"]),
    ];
    let mut previous = first;
    for (what, from, to, rebuilt) in edits {
        let text = std::fs::read_to_string(&scenario).unwrap();
        std::fs::write(&scenario, text.replacen(from, to, 1)).unwrap();
        let done = live.reload(ctx, &mut renderer, std::slice::from_ref(&scenario)).unwrap();
        assert_eq!(done.rebuilt, rebuilt, "{what}");
        let reloaded = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
        let fresh = fresh_render(&scenario);
        if reloaded != fresh {
            save_on_failure(&format!("{what}-reloaded"), &reloaded);
            save_on_failure(&format!("{what}-fresh"), &fresh);
        }
        assert!(reloaded == fresh, "{what}: the reloaded scene draws what a fresh one draws");
        assert!(reloaded != previous, "{what}: the edit shows");
        previous = reloaded;
    }
    // The terrain, through its file alone.
    let ground = scenario.with_file_name("ground.png");
    write_ground(&ground, 0.2);
    let done = live.reload(ctx, &mut renderer, std::slice::from_ref(&ground)).unwrap();
    assert_eq!(done.rebuilt, ["terrain", "scatter", "placed trees"]);
    let reloaded = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    assert!(reloaded == fresh_render(&scenario), "terrain: the reloaded scene draws what a fresh one draws");
    assert!(reloaded != previous, "terrain: the edit shows");
}

#[test]
fn a_failed_reload_changes_nothing() {
    let ctx = gpu();
    let scenario = scratch_scene("failed");
    let mut live = LiveScene::load(ctx, &scenario, Some(cache())).unwrap();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    let before = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    let good = std::fs::read_to_string(&scenario).unwrap();
    // A sun edit and a bad mask in one save: neither may be applied.
    let bad = good.replace("09:00:00Z", "15:00:00Z").replace("seed: 1)", "seed: 1, mask: \"nowhere.png\")");
    std::fs::write(&scenario, bad).unwrap();
    let err = live.reload(ctx, &mut renderer, std::slice::from_ref(&scenario)).unwrap_err();
    assert!(err.describe().contains("forest[0].mask"), "{}", err.describe());
    assert!(render_preview(ctx, &mut renderer, &live.scene, SIZE, 0) == before, "the last good scene stays");
}

#[test]
fn shaders_that_fail_validation_keep_the_old_pipelines() {
    let ctx = gpu();
    let scenario = scratch_scene("shaders");
    let live = LiveScene::load(ctx, &scenario, Some(cache())).unwrap();
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    let before = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    let dir = scenario.with_file_name("shaders");
    std::fs::create_dir_all(&dir).unwrap();
    for name in ShaderSet::file_names() {
        std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders").join(name), dir.join(name)).unwrap();
    }
    let sky = dir.join("sky.wgsl");
    let text = std::fs::read_to_string(&sky).unwrap();
    // A syntax error, then a type error that parses: both are refused.
    for broken in [text.replace("fn fs_main(", "fn fs_main(("), text.replace("let up = dir.z;", "let up = dir;")] {
        std::fs::write(&sky, broken).unwrap();
        let err = renderer.reload_shaders(&ctx.device, ShaderSet::load_dir(&dir).unwrap()).unwrap_err();
        assert!(err.contains("sky.wgsl:"), "the error names the shader file and line: {err}");
        let after = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
        if after != before {
            save_on_failure("broken-shader", &after);
        }
        assert!(after == before, "the old pipelines keep drawing: {err}");
    }
    // A valid edit is taken: the sky turns black.
    std::fs::write(&sky, text.replace("var radiance: vec3<f32>;", "var radiance: vec3<f32>;\n    if (true) { return vec4<f32>(0.0, 0.0, 0.0, 1.0); }")).unwrap();
    renderer.reload_shaders(&ctx.device, ShaderSet::load_dir(&dir).unwrap()).expect("a valid shader edit is taken");
    let after = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    let corner = after.get_pixel(SIZE.0 / 2, 0);
    assert_eq!(&corner.0[..3], &[0, 0, 0], "the sky at the top of the frame is now black");
    assert!(before.get_pixel(SIZE.0 / 2, 0).0[2] > 100, "it was blue before");
}

#[test]
fn a_texture_edit_rebakes_the_species_that_uses_it() {
    let ctx = gpu();
    let scenario = scratch_scene("texture");
    let dir = scenario.parent().unwrap().to_owned();
    let texture = |rgb: [u8; 3]| image::RgbaImage::from_pixel(4, 4, image::Rgba([rgb[0], rgb[1], rgb[2], 255])).save(dir.join("card.png")).unwrap();
    texture([200, 40, 40]);
    std::fs::write(dir.join("card.mtl"), "newmtl card\nKd 1 1 1\nmap_Kd card.png\n").unwrap();
    // Two crossed textured cards, 1 wide and 2 tall: a crude tree seen from any side.
    let obj = "mtllib card.mtl\nv -0.5 0 0\nv 0.5 0 0\nv 0.5 0 2\nv -0.5 0 2\nv 0 -0.5 0\nv 0 0.5 0\nv 0 0.5 2\nv 0 -0.5 2\n\
               vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl card\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 5/1 6/2 7/3\nf 5/1 7/3 8/4\n";
    std::fs::write(dir.join("card.obj"), obj).unwrap();
    let text = std::fs::read_to_string(&scenario).unwrap();
    let text = text
        .replace("species: [", "species: [\n        (name: \"card\", height_m: 14.0, model: Mesh(path: \"card.obj\", up_axis: Z)),")
        .replace("lightfield:", "trees: [(species: \"card\", position: (300.0, 170.0))],\n    lightfield:");
    std::fs::write(&scenario, text).unwrap();
    let mut live = LiveScene::load(ctx, &scenario, Some(cache())).unwrap();
    assert!(live.files().contains(&dir.join("card.png")), "the texture is watched: {:?}", live.files());
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    let before = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    texture([40, 40, 200]);
    let done = live.reload(ctx, &mut renderer, &[dir.join("card.png")]).unwrap();
    assert_eq!(done.rebuilt, ["bake card"]);
    let after = render_preview(ctx, &mut renderer, &live.scene, SIZE, 0);
    assert!(after != before, "the new texture shows");
    assert!(after == fresh_render(&scenario), "the reloaded scene draws what a fresh one draws");
}
