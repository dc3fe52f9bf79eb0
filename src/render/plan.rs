//! The render plan: the passes a scene needs, in recording order, and why the others are left
//! out. Printed and logged, so that what a frame costs can be traced to what the scene asked for.

use crate::scene::Scene;
use std::fmt;

/// The passes a scene needs, in order, with why others are absent. Passes the scene does not
/// need are not created.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderPlan {
    /// Pass names in recording order; these are the names in `budget.json`.
    pub passes: Vec<&'static str>,
    /// One line per pass or resource left out, and why.
    pub omitted: Vec<String>,
    /// Terrain resources: heightmap samples, chunks, levels of detail.
    pub terrain: String,
}

impl fmt::Display for RenderPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "render plan: {} | terrain {}", self.passes.join(" → "), self.terrain)?;
        for o in &self.omitted {
            write!(f, " | {o}")?;
        }
        Ok(())
    }
}

/// The cheaper modes that take over smaller and more distant trees, as the plan prints them.
fn lod_tiers(render: &crate::scenario::RenderDesc) -> String {
    let p = &render.impostor;
    let mut out = String::new();
    if super::forest::wanted_mid(render.trees, p) {
        out += &format!(", {} below {} px", p.mid_mode.name(), p.mid_below_px);
    }
    if super::forest::wanted_far(render.trees, p.far_mode) {
        let by_size = if p.far_below_px > 0.0 { format!(" below {} px or", p.far_below_px) } else { String::new() };
        out += &format!(", {}{by_size} past {} m", p.far_mode.name(), p.far_distance_m);
    }
    out
}

/// The terrain's and the sky's pipelines, by name: `terrain shade` carries the features
/// compiled into it.
pub(crate) fn base_pipelines(canopy: bool, water: bool) -> Vec<String> {
    let mut shade = String::from("terrain shade");
    for (on, what) in [(canopy, " +canopy"), (water, " +water")] {
        if on {
            shade += what;
        }
    }
    vec!["sky".into(), "terrain depth".into(), "terrain shadow".into(), shade]
}

/// The render pipelines a renderer of `scene` compiles when it draws trees as `mode`, by name,
/// sorted, without a device: what `sylva plan` prints and `budget.json` records after a run.
pub fn pipelines_for(scene: &Scene, mode: crate::scenario::TreeMode) -> Vec<String> {
    // As the renderer builds it: the scatter's coverage, with the forest pass's far-field
    // statistics (none without trees drawn).
    let canopy = scene.draws_trees() && !scene.forest.is_empty() && crate::forest::canopy::CoverageMap::for_scene(scene).total().iter().any(|&t| t > 0.0);
    let mut names = base_pipelines(canopy, scene.terrain.heightmap.has_water());
    if scene.draws_trees() {
        names.extend(super::forest::planned_names(mode, &scene.render.impostor));
    }
    names.sort();
    names
}

impl RenderPlan {
    /// The plan for `scene` drawn with `render`'s settings (the scenario's, or a host's
    /// override of its tree mode) and `lightfields` light fields.
    pub fn for_scene(scene: &Scene, render: &crate::scenario::RenderDesc, lightfields: usize) -> RenderPlan {
        let hm = &scene.terrain.heightmap;
        let chunks = &scene.terrain.chunks;
        // The terrain's depth, then its light where that depth holds ground.
        let mut passes = vec!["terrain", "terrain_shade"];
        let mut omitted = Vec::new();
        if scene.draws_trees() {
            passes.splice(0..0, ["shadow", "shadow_far"]);
            omitted.push("shadow passes only in frames with the sun above the horizon, each cascade's only when its map needs drawing".to_owned());
        } else {
            omitted.push("no shadow pass: nothing casts shadows without trees".to_owned());
        }
        let streams = scene.streams_forest();
        if !scene.draws_trees() {
            omitted.push("no forest pass: the scenario draws no trees".into());
        } else {
            passes.extend(["forest", "forest_light"]);
            omitted.push(format!(
                "forest: {} placed trees and {} scattered layers within {} m, {} species as {}{}, {lightfields} light fields",
                scene.trees.len(),
                if streams { scene.forest.len() } else { 0 },
                render.forest_distance_m,
                scene.species.len(),
                render.trees.name(),
                lod_tiers(render)
            ));
        }
        // The sky last, where nothing nearer was drawn: the depth test skips the rest.
        passes.push("sky");
        RenderPlan {
            passes,
            omitted,
            terrain: format!(
                "{}×{} samples, {}×{} chunks of {} cells, {} levels of detail",
                hm.width,
                hm.height,
                chunks.chunks_x,
                chunks.chunks_y,
                chunks.chunk_cells,
                chunks.lod_count()
            ),
        }
    }
}

/// Whether any tree of `scene` may be in view of `input` in a picture of `aspect`: a placed
/// tree whose box meets the view, or a forest tile within the forest distance that can hold
/// trees and meets it. Conservative: where it answers false, the forest pass draws nothing and
/// is skipped; where true, trees may still all be culled or faded.
pub fn trees_may_be_in_view(scene: &Scene, input: &crate::render::FrameInput, aspect: f64) -> bool {
    use crate::forest::scatter::{expected_count, TILE_M};
    use glam::{DVec2, DVec3};
    let draw = scene.render.draw_distance_m;
    let frustum = crate::terrain::Frustum::from_view_proj(super::uniforms::culling_view_proj(input, aspect, draw));
    let eye = input.camera.position;
    let placed = scene.trees.iter().any(|t| {
        let r = DVec3::new(t.height, t.height, 0.0);
        frustum.intersects_box(t.base - r - eye, t.base + DVec3::new(t.height, t.height, 1.5 * t.height) - eye)
    });
    if placed || !scene.streams_forest() {
        return placed;
    }
    let hm = &scene.terrain.heightmap;
    let reach = scene.render.forest_distance_m.min(draw);
    let tallest = scene.tallest_tree_m();
    let (lo, hi) = ((eye.truncate() - DVec2::splat(reach)) / TILE_M, (eye.truncate() + DVec2::splat(reach)) / TILE_M);
    for ty in lo.y.floor() as i64..=hi.y.floor() as i64 {
        for tx in lo.x.floor() as i64..=hi.x.floor() as i64 {
            let a = DVec2::new(tx as f64, ty as f64) * TILE_M;
            let b = a + DVec2::splat(TILE_M);
            let on_terrain = b.x > hm.origin.x && b.y > hm.origin.y && a.x < hm.origin.x + hm.size().x && a.y < hm.origin.y + hm.size().y;
            if !on_terrain || expected_count(&scene.forest, a, b) <= 0.0 {
                continue;
            }
            let (g0, g1) = hm.height_bounds_in(a, b);
            let (box_lo, box_hi) = (a.extend(f64::from(g0)) - eye, b.extend(f64::from(g1) + tallest) - eye);
            if frustum.intersects_box(box_lo, box_hi) {
                return true;
            }
        }
    }
    false
}
