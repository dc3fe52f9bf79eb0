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

impl RenderPlan {
    /// The plan for `scene` with `lightfields` light fields.
    pub(super) fn for_scene(scene: &Scene, lightfields: usize) -> RenderPlan {
        let hm = &scene.terrain.heightmap;
        let chunks = &scene.terrain.chunks;
        // The terrain's depth, then its light where that depth holds ground.
        let mut passes = vec!["terrain", "terrain_shade"];
        let mut omitted = Vec::new();
        if scene.draws_trees() {
            passes.insert(0, "shadow");
            omitted.push("shadow pass only in frames with the sun above the horizon".to_owned());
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
                scene.render.forest_distance_m,
                scene.species.len(),
                scene.render.trees.name(),
                lod_tiers(&scene.render)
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
