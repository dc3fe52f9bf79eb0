//! sylva's own hosts of the renderer: offscreen targets and the headless flythrough.

pub mod fly;
pub mod headless;
