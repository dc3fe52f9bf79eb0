//! `sylva plan`: what a scenario's flight will build and run, and what it leaves out and why,
//! worked out on the CPU without a GPU or a frame rendered. `fly` records in `budget.json`
//! what it did build (`resources`) and ran (each frame's passes), to check the plan against.

use crate::render::{pipelines_for, trees_may_be_in_view, FrameInput, RenderPlan};
use crate::scenario::{TreeMode, WorkEstimate};
use crate::scene::Scene;
use std::fmt::Write;
use std::path::Path;

/// What a run of consecutive frames does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame.
    pub start: u64,
    /// One past the last frame.
    pub end: u64,
    /// The shadow passes run (trees cast shadows and the sun is up).
    pub shadows: bool,
    /// The forest passes run (some tree may be in view).
    pub forest: bool,
}

/// Each frame's passes, as runs of frames that do the same (see [`FrameRange`]).
pub fn frame_ranges(scene: &Scene, size: (u32, u32)) -> Vec<FrameRange> {
    let aspect = f64::from(size.0) / f64::from(size.1);
    let mut out: Vec<FrameRange> = Vec::new();
    for k in 0..scene.frame_count {
        let input: FrameInput = scene.frame_input(k);
        // As the renderer decides (render::Renderer::render): shadows need trees and a sun.
        let shadows = scene.draws_trees() && crate::lighting::lighting(&input.sun).sun_irradiance.max_element() > 0.0;
        // The first frame warms the forest's pipelines up whatever it shows.
        let forest = scene.draws_trees() && (k == 0 || trees_may_be_in_view(scene, &input, aspect));
        match out.last_mut() {
            Some(r) if r.shadows == shadows && r.forest == forest => r.end = k + 1,
            _ => out.push(FrameRange { start: k, end: k + 1, shadows, forest }),
        }
    }
    out
}

/// The plan of `scene` (loaded with `estimate`) flown at `size` with trees drawn as `mode`,
/// light fields looked up in `cache`: the text `sylva plan` prints.
pub fn describe(scene: &Scene, estimate: &WorkEstimate, mode: TreeMode, size: (u32, u32), cache: Option<&Path>) -> String {
    let render = crate::scenario::RenderDesc { trees: mode, ..scene.render.clone() };
    let in_use = scene.species_in_use();
    let species = if scene.draws_trees() { in_use.iter().filter(|&&u| u).count() } else { 0 };
    // Meshes alone read no light field (see `light_fields`).
    let geometry = mode == TreeMode::Geometry;
    let plan = RenderPlan::for_scene(scene, &render, if geometry { 0 } else { species });
    let mut out = format!("plan of {}: {} frames at {}×{}, trees as {}\n", scene.name, scene.frame_count, size.0, size.1, mode.name());
    let _ = writeln!(out, "  passes       {}", plan.passes.join(" → "));
    for o in &plan.omitted {
        let _ = writeln!(out, "               {o}");
    }
    let pipelines = pipelines_for(scene, mode);
    let _ = writeln!(out, "  pipelines    {}: {}", pipelines.len(), pipelines.join(", "));
    let _ = writeln!(out, "  light fields {}", light_fields(scene, &in_use, mode, cache));
    let _ = writeln!(out, "  terrain      {}", plan.terrain);
    let mut estimate = estimate.clone();
    if geometry {
        estimate.gpu.lightfields = 0;
    }
    let _ = writeln!(out, "  textures and GPU memory (estimated)\n{}", estimate.describe().lines().filter(|l| l.contains("GPU memory")).collect::<Vec<_>>().join("\n"));
    let _ = writeln!(out, "  frames");
    for r in frame_ranges(scene, size) {
        let mut skipped = Vec::new();
        if !r.shadows {
            skipped.push(if scene.draws_trees() { "shadow passes (the sun is below the horizon)" } else { "shadow passes (no trees cast shadows)" });
        }
        if !r.forest {
            skipped.push(if scene.draws_trees() { "forest passes (no tree in view)" } else { "forest passes (no trees)" });
        }
        let runs = if skipped.is_empty() { "every pass".to_owned() } else { format!("skipped: {}", skipped.join(", ")) };
        let _ = writeln!(out, "    {:>7}..{:<7} {runs}", r.start, r.end);
    }
    out
}

/// Each species' light field: loaded from the cache, baked into it, or none for a species no
/// tree uses; none at all for trees drawn as meshes.
fn light_fields(scene: &Scene, in_use: &[bool], mode: TreeMode, cache: Option<&Path>) -> String {
    if !scene.draws_trees() {
        return "none: the scenario draws no trees".into();
    }
    if mode == TreeMode::Geometry {
        return "none: the trees are drawn as meshes, which find the sun's path through their crowns in the shadow map, and the far field's statistics in their own views (rasterised on the CPU)".into();
    }
    let s = scene.bake;
    let views = s.layout.count();
    let each: Vec<String> = scene
        .species
        .iter()
        .zip(in_use)
        .map(|(sp, &used)| {
            if !used {
                return format!("{} none, no tree uses it", sp.name);
            }
            let key = crate::lightfield::cache::key(&sp.model, &s);
            match cache.map(|dir| crate::lightfield::cache::path(dir, &sp.name, &key)) {
                Some(file) if file.is_file() => format!("{} loaded from the cache ({})", sp.name, file.display()),
                Some(file) => format!("{} baked, {views} views of {}² ({})", sp.name, s.resolution, file.display()),
                None => format!("{} baked, {views} views of {}² (no cache)", sp.name, s.resolution),
            }
        })
        .collect();
    let baked = in_use.iter().filter(|&&u| u).count();
    format!("{baked}: {}", each.join("; "))
}
