//! Bringing a renderer up to date after a reload: rebuilding only the passes and resources a
//! change touches, and swapping in new shaders only when they pass validation (built inside a
//! wgpu error scope; on an error the old pipelines stay).

use super::{forest, sky, RenderPlan, Renderer, ShaderSet};
use crate::forest::canopy::CoverageMap;
use crate::lightfield::LightFieldBake;
use crate::reload::Changes;
use crate::scene::Scene;
use std::sync::Arc;

impl Renderer {
    /// Brings the GPU side up to `scene` after `Scene::apply(changes)`, rebuilding only what
    /// `changes` names. `lightfields` holds every species' light field, in order, with those
    /// of `changes.species` (or all, for `species_list`) cooked anew. The tree mode returns to
    /// the scenario's: a host that overrides it sets it again.
    pub fn apply(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, scene: &Scene, changes: &Changes, lightfields: &[LightFieldBake]) {
        if changes.scatter {
            // Tiles are scattered again as the camera needs them.
            self.tiles = Default::default();
        }
        let new_forest = changes.species_list || scene.draws_trees() != self.forest.is_some();
        if new_forest {
            self.forest = scene.draws_trees().then(|| {
                forest::ForestPass::new(device, queue, &self.frame_layout, self.color_format, scene, lightfields, self.shaders.clone(), scene.render.trees)
            });
        } else if let Some(forest) = &mut self.forest {
            for &k in &changes.species {
                if let Some(bake) = lightfields.get(k) {
                    forest.replace_species(device, queue, scene, k, bake);
                }
            }
        }
        // The terrain pass draws the canopy layer from the scatter over the terrain and the
        // species' far-field statistics, which the forest pass (just brought up to date) holds.
        if changes.terrain || changes.scatter || changes.species_list {
            self.canopy_map = CoverageMap::for_scene(scene);
        }
        if changes.terrain || changes.scatter || new_forest || !changes.species.is_empty() {
            self.rebuild_terrain(device, queue, scene);
        }
        self.set_settings(device, scene.render.clone());
        self.plan = RenderPlan::for_scene(scene, &scene.render, lightfields.len());
    }

    /// Builds every pipeline anew from `shaders`. If the shaders fail validation (WGSL
    /// errors, a changed interface), the old pipelines stay and the error is returned.
    pub fn reload_shaders(&mut self, device: &wgpu::Device, shaders: ShaderSet) -> Result<(), String> {
        let shaders = Arc::new(shaders);
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let sky = sky::SkyPass::new(device, &self.frame_layout, self.color_format, &shaders);
        let old_terrain = self.terrain.rebuild_pipelines(device, &self.frame_layout, self.color_format, &shaders);
        let old_forest = self.forest.as_mut().map(|f| f.rebuild_pipelines(device, shaders.clone()));
        match pollster::block_on(scope.pop()) {
            None => {
                self.sky = sky;
                self.shaders = shaders;
                Ok(())
            }
            Some(error) => {
                self.terrain.restore_pipelines(old_terrain);
                if let (Some(f), Some(old)) = (self.forest.as_mut(), old_forest) {
                    f.restore_pipelines(old);
                }
                Err(shaders.locate_in_message(&error.to_string()))
            }
        }
    }
}
