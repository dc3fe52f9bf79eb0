//! WGSL sources, composed from the files in `shaders/`: each pipeline's file is prefixed with
//! the shared `frame.inc.wgsl`.

/// Shared per-frame declarations.
const FRAME_INC: &str = include_str!("../../shaders/frame.inc.wgsl");

/// The sky pipeline's source.
pub fn sky() -> String {
    compose(include_str!("../../shaders/sky.wgsl"))
}

/// The terrain pipeline's source.
pub fn terrain() -> String {
    compose(include_str!("../../shaders/terrain.wgsl"))
}

/// Every pipeline's source with its name, for validation in tests.
pub fn all() -> Vec<(&'static str, String)> {
    vec![("sky", sky()), ("terrain", terrain())]
}

fn compose(body: &str) -> String {
    format!("{FRAME_INC}\n{body}")
}
