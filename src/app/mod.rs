//! sylva's own hosts of the renderer: offscreen targets and the headless flythrough.

pub mod bake;
pub mod fly;
pub mod headless;
