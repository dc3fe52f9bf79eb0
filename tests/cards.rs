//! Distant billboards' tapered cards on lavapipe (`sylva::lightfield::silhouette::TaperedCard`):
//! every pixel a billboard shows, and every texel its shadow caster darkens, lies on its card.
//!
//! Drawn on the sphere's whole square, a billboard shows exactly what its coverage test passes.
//! The same square with every fragment off the tapered card discarded must then draw the same
//! picture, byte for byte: both rasterise the same triangles, so the only pixels that can differ
//! are ones the coverage test passes off the card. (Drawn on the tapered card itself, the
//! picture differs by a few pixels a frame, where the card's smaller triangles interpolate the
//! view's image point to other roundings.)

use std::path::{Path, PathBuf};
use sylva::app::headless::COLOR_FORMAT;
use sylva::app::live::LiveScene;
use sylva::app::watch::render_preview;
use sylva::gpu::GpuContext;
use sylva::render::{Renderer, ShaderSet};

const SIZE: (u32, u32) = (320, 180);

/// Whether a billboard's card point `uv` lies off the tapered card of view `v` at level `lod`,
/// shrunk about its centre to `scale` of its size (1: the card itself).
const OFF_CARD: &str = "
fn off_tapered_card(v: u32, lod: f32, uv: vec2<f32>, scale: f32) -> bool {
    let levels = countTrailingZeros(species.counts.w) + 1u;
    let card = lf_cards[v * levels + min(u32(lod), levels - 1u)];
    let centre = 0.25 * vec2<f32>(card.x.x + card.x.y + card.x.z + card.x.w, 2.0 * (card.y.x + card.y.y));
    let p = centre + (vec2<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0) - centre) / scale;
    let t = (p.y - card.y.x) / max(card.y.y - card.y.x, 1e-6);
    return p.y < card.y.x || p.y > card.y.y || p.x < mix(card.x.x, card.x.z, t) || p.x > mix(card.x.y, card.x.w, t);
}
";

/// The built-in shaders with billboards and their casters drawn on the sphere's square, and
/// with `clip_scale`, their fragments off the tapered card (shrunk to that scale) discarded.
fn square_cards(dir: &Path, clip_scale: Option<f32>) -> ShaderSet {
    std::fs::create_dir_all(dir).unwrap();
    let shaders = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for name in ShaderSet::file_names() {
        std::fs::copy(shaders.join(name), dir.join(name)).unwrap();
    }
    let file = dir.join("cards.inc.wgsl");
    let mut text = std::fs::read_to_string(&file).unwrap();
    let mut edit = |from: &str, to: &str| {
        assert!(text.contains(from), "cards.inc.wgsl no longer holds {from:?}");
        text = text.replacen(from, to, 1);
    };
    edit(
        "let c = tapered_card_corner(v, lod, k);",
        "let c = vec2<f32>(select(-1.0, 1.0, k % 4u == 1u || k % 4u == 2u), select(-1.0, 1.0, k % 4u >= 2u));",
    );
    if let Some(scale) = clip_scale {
        edit(
            "|| faded_out(in.position.xy, in.tree.y)) {",
            &format!("|| faded_out(in.position.xy, in.tree.y) || off_tapered_card(in.id.y & 0xffffu, in.tree.x, in.card_uv, {scale:?})) {{"),
        );
        edit("if (coverage < alpha_cut(in.lod)) {", &format!("if (coverage < alpha_cut(in.lod) || off_tapered_card(in.view, in.lod, in.card_uv, {scale:?})) {{"));
        text.push_str(OFF_CARD);
    }
    std::fs::write(&file, text).unwrap();
    ShaderSet::load_dir(dir).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cards").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Frame `frame` of `scenario`, drawn with `shaders`.
fn render(ctx: &GpuContext, live: &LiveScene, shaders: ShaderSet, frame: u64) -> image::RgbaImage {
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    renderer.reload_shaders(&ctx.device, shaders).expect("the edited shaders build");
    render_preview(ctx, &mut renderer, &live.scene, SIZE, frame)
}

fn differing_pixels(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count()
}

#[test]
fn every_pixel_a_billboard_shows_and_every_shadow_it_casts_lies_on_its_tapered_card() {
    let ctx = sylva::gpu::create_headless(None).expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)");
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lightfields");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The dense stand's fir seen from 1,000 m (some 20,000 billboards at levels 3 to 6), and the
    // demo's oak and spruce (its first frame and one low over the valley, where billboards are
    // seen larger), each under a sun high enough for the near shadow map.
    for (scenario, frame) in [("scenarios/views/dense_1000m.ron", 0), ("scenarios/demo.ron", 0), ("scenarios/demo.ron", 600)] {
        let live = LiveScene::load(&ctx, &root.join(scenario), Some(cache.clone())).unwrap();
        let name = format!("{}-{frame}", Path::new(scenario).file_stem().unwrap().to_string_lossy());
        let square = render(&ctx, &live, square_cards(&scratch(&format!("{name}-square")), None), frame);
        let clipped = render(&ctx, &live, square_cards(&scratch(&format!("{name}-clipped")), Some(1.0)), frame);
        let differ = differing_pixels(&square, &clipped);
        if differ > 0 {
            let dir = scratch(&format!("{name}-failed"));
            std::fs::create_dir_all(&dir).unwrap();
            square.save(dir.join("square.png")).unwrap();
            clipped.save(dir.join("clipped-to-the-card.png")).unwrap();
        }
        assert_eq!(differ, 0, "{scenario} frame {frame}: pixels a billboard or its shadow shows off its tapered card");
        // The comparison sees a card too small: shrunk to three quarters, it cuts the trees' edges.
        let shrunk = render(&ctx, &live, square_cards(&scratch(&format!("{name}-shrunk")), Some(0.75)), frame);
        let cut = differing_pixels(&square, &shrunk);
        eprintln!("{scenario} frame {frame}: a card shrunk to three quarters changes {cut} pixels");
        assert!(cut > 20, "{scenario} frame {frame}: a card shrunk to three quarters changes only {cut} pixels");
    }
}
