//! Spherical light fields: the view layout, the bake of a model into every view (cook), the
//! on-disk cache of bakes, and their textures on the GPU (serve).

pub mod bake;
pub mod cache;
pub mod crown_light;
mod crown_points;
pub mod far_field;
pub mod mesh_views;
pub mod silhouette;
pub mod textures;
pub mod views;

pub use bake::{BakeSettings, LightFieldBake};
pub use textures::{cook, CookReport, LightFieldTextures};
pub use views::{ViewLayout, ViewWeights};

/// A scene's light fields by species index: one per species in order (`[LightFieldBake]`, as
/// hosts and the viewer cook them), or one or none per species (`[Option<LightFieldBake>]`:
/// `fly` bakes none for a species no tree uses).
pub trait SpeciesLightFields {
    /// The light field of species `k`, if it has one.
    fn of(&self, k: usize) -> Option<&LightFieldBake>;
    /// How many species have one.
    fn count(&self) -> usize;
}

impl SpeciesLightFields for [LightFieldBake] {
    fn of(&self, k: usize) -> Option<&LightFieldBake> {
        self.get(k)
    }
    fn count(&self) -> usize {
        self.len()
    }
}

impl SpeciesLightFields for [Option<LightFieldBake>] {
    fn of(&self, k: usize) -> Option<&LightFieldBake> {
        self.get(k).and_then(Option::as_ref)
    }
    fn count(&self) -> usize {
        self.iter().flatten().count()
    }
}

impl SpeciesLightFields for Vec<LightFieldBake> {
    fn of(&self, k: usize) -> Option<&LightFieldBake> {
        self.as_slice().of(k)
    }
    fn count(&self) -> usize {
        self.len()
    }
}

impl SpeciesLightFields for Vec<Option<LightFieldBake>> {
    fn of(&self, k: usize) -> Option<&LightFieldBake> {
        self.as_slice().of(k)
    }
    fn count(&self) -> usize {
        self.as_slice().count()
    }
}
