//! The forest's overdraw, as issue 10 measures it: fragment-shader invocations of the forest
//! pass (from pipeline statistics) per forest pixel shown, at given frames of a scenario's
//! flythrough. The billboards' deferred light (`forest_light`, a full-screen triangle per
//! species) is counted apart: llvmpipe counts its invocations for every stamp of the
//! triangle, the stencil test's rejects too, whose shader does not run.
//!
//! A forest pixel shown is one whose depth changes when the scene's trees are left out: the
//! frame is rendered twice, once as it is and once without its placed trees and scattered
//! layers. Depth, not colour, because the canopy layer and the shadows also change the
//! ground's colour where trees stand.
//!
//! llvmpipe counts 16 invocations for every 4 × 4 block a triangle's shader runs on, however
//! few of its pixels the triangle covers (`ps_invocations *= LP_RASTER_BLOCK_SIZE²`). So the
//! example also prints that granularity's floor, 16 × the blocks of the picture's 4 × 4 grid
//! that hold a forest pixel shown, per forest pixel shown (what a forest drawn with each such
//! block shaded once and no other would count), and the forest pass's invocations over it:
//! its overdraw in blocks.
//!
//! ```text
//! cargo run --release --example overdraw -- scenarios/demo.ron 640x360 10 29 120 600
//! ```

use std::path::Path;
use sylva::app::headless::{HeadlessTarget, COLOR_FORMAT};
use sylva::budget::GpuTimer;
use sylva::gpu::GpuContext;
use sylva::lightfield::LightFieldBake;
use sylva::{Renderer, Scene};

/// Frame `k` of `scene` rendered alone, its forest streamed in first: its depth and the
/// fragment-shader invocations of the forest pass and of the billboards' light.
fn render(ctx: &GpuContext, scene: &Scene, lightfields: &[Option<LightFieldBake>], k: u64, size: (u32, u32)) -> anyhow::Result<(Vec<f32>, [u64; 2])> {
    let mut renderer = Renderer::with_tree_mode(&ctx.device, &ctx.queue, scene, lightfields, COLOR_FORMAT, scene.render.trees);
    let target = HeadlessTarget::new(&ctx.device, size);
    let input = scene.frame_input(k);
    renderer.stream_forest_now(scene, &input);
    let mut timer = GpuTimer::with_statistics(&ctx.device, &ctx.queue).ok_or_else(|| anyhow::anyhow!("the adapter has no pipeline statistics"))?;
    let mut invocations = [0; 2];
    // The shadow maps of a frame out of sequence are drawn over its first frames: the last of
    // three is measured.
    for pass in 0..3 {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        timer.begin_frame();
        renderer.render(&ctx.queue, &mut encoder, scene, &input, &target.targets(), Some(&mut timer));
        timer.resolve(&mut encoder);
        target.copy_depth_to_readback(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        if pass == 2 {
            let counts = timer.read_statistics(&ctx.device, &ctx.queue);
            let of = |pass: &str| counts.iter().filter(|(name, _)| *name == pass).map(|(_, c)| c.fragment_invocations).sum();
            invocations = [of("forest"), of("forest_light")];
        }
    }
    Ok((target.read_depth(&ctx.device), invocations))
}

/// How many blocks of the 4 × 4 grid over a picture `width` pixels wide (rows of `mask`) hold
/// a pixel set in `mask`.
fn blocks_holding(mask: &[bool], width: usize) -> usize {
    let height = mask.len() / width;
    let mut blocks = std::collections::HashSet::new();
    for (i, _) in mask.iter().enumerate().filter(|&(_, &m)| m) {
        blocks.insert((i % width / 4, i / width / 4));
    }
    debug_assert!(blocks.len() <= width.div_ceil(4) * height.div_ceil(4));
    blocks.len()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, size, frames @ ..] = args.as_slice() else {
        anyhow::bail!("usage: overdraw SCENARIO WxH FRAME...");
    };
    let (w, h) = size.split_once('x').ok_or_else(|| anyhow::anyhow!("size {size}: expected WxH"))?;
    // The bounds `sylva fly --size` holds a size to.
    let size = sylva::scenario::check_image_size(w.parse()?, h.parse()?).map_err(anyhow::Error::msg)?;
    let frames: Vec<u64> = frames.iter().map(|f| f.parse()).collect::<Result<_, _>>()?;
    let ctx = sylva::gpu::create_headless(None)?;
    let scenario = sylva::scenario::load_file(Path::new(path))?;
    let scene = Scene::build(&scenario)?;
    let cache = sylva::app::bake::default_cache_dir();
    let lightfields: Vec<Option<LightFieldBake>> = sylva::app::bake::cook_scene(&ctx, &scene, Some(&cache))?.into_iter().map(|c| c.map(|c| c.bake)).collect();
    let mut bare = Scene::build(&scenario)?;
    bare.trees.clear();
    bare.forest.clear();
    println!("frame  forest invocations  forest pixels shown  per pixel  block floor  per floor  forest_light counted");
    for k in frames {
        let (with_trees, [forest, light]) = render(&ctx, &scene, &lightfields, k, size)?;
        let (without, _) = render(&ctx, &bare, &lightfields, k, size)?;
        let is_shown: Vec<bool> = with_trees.iter().zip(&without).map(|(a, b)| a != b).collect();
        let shown = is_shown.iter().filter(|&&s| s).count().max(1);
        let floor = 16 * blocks_holding(&is_shown, size.0 as usize) as u64;
        println!(
            "{k:>5}  {forest:>18}  {shown:>19}  {:>9.2}  {:>11.2}  {:>9.2}  {light:>20}",
            forest as f64 / shown as f64,
            floor as f64 / shown as f64,
            forest as f64 / floor.max(1) as f64
        );
    }
    Ok(())
}
