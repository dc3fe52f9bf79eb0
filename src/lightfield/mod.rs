//! Spherical light fields: the view layout, the bake of a model into every view (cook), the
//! on-disk cache of bakes, and their textures on the GPU (serve).

pub mod bake;
pub mod cache;
pub mod far_field;
pub mod textures;
pub mod views;

pub use bake::{BakeSettings, LightFieldBake};
pub use textures::{cook, CookReport, LightFieldTextures};
pub use views::{ViewLayout, ViewWeights};
