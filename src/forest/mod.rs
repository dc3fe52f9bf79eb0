//! Tree species: models from sylva's generator or from OBJ files, with their self-occlusion.

pub mod atlas;
pub mod canopy;
pub mod model;
pub mod obj;
pub mod occlusion;
pub mod procedural;
pub mod scatter;
pub mod stream;

pub use model::{Bounds, TreeModel, TreeVertex};
pub use obj::ModelError;

use crate::scenario::{ModelDesc, SpeciesDesc};
use glam::Vec3;

/// Builds a species' model (generated or loaded, normalised to height 1) with its occlusion.
pub fn build_model(species: &SpeciesDesc) -> Result<TreeModel, ModelError> {
    let mut model = match &species.model {
        ModelDesc::Procedural(p) => procedural::generate(p),
        ModelDesc::Mesh { path, up_axis, color } => {
            obj::load_obj(path, *up_axis, Vec3::new(color.0 as f32, color.1 as f32, color.2 as f32))?
        }
    };
    occlusion::compute_occlusion(&mut model);
    Ok(model)
}
