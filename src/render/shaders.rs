//! WGSL sources, composed from the files in `shaders/`: each pipeline's file is prefixed with
//! the shared `frame.inc.wgsl` (and the tree pipelines' with `views.inc.wgsl` and
//! `lightfield.inc.wgsl`).

/// Shared per-frame declarations.
const FRAME_INC: &str = include_str!("../../shaders/frame.inc.wgsl");
/// The view layout and weights, mirroring src/lightfield/views.rs.
const VIEWS_INC: &str = include_str!("../../shaders/views.inc.wgsl");
/// A species' light field bindings and the light's path through the crown.
const LIGHTFIELD_INC: &str = include_str!("../../shaders/lightfield.inc.wgsl");

/// Pipeline names with their files.
const PIPELINES: [(&str, &str); 4] = [
    ("sky", include_str!("../../shaders/sky.wgsl")),
    ("terrain", include_str!("../../shaders/terrain.wgsl")),
    ("tree_mesh", include_str!("../../shaders/tree_mesh.wgsl")),
    ("impostor", include_str!("../../shaders/impostor.wgsl")),
];

/// The composed source of pipeline `name`.
///
/// # Panics
/// If `name` is not one of sylva's pipelines (a programming error).
pub fn source(name: &str) -> String {
    let body = PIPELINES.iter().find(|(n, _)| *n == name).map(|(_, b)| *b).unwrap_or_else(|| panic!("no shader {name}"));
    let trees = if name == "impostor" || name == "tree_mesh" { format!("{VIEWS_INC}\n{LIGHTFIELD_INC}") } else { String::new() };
    format!("{FRAME_INC}\n{trees}\n{body}")
}

/// Every pipeline's source with its name, for validation in tests.
pub fn all() -> Vec<(&'static str, String)> {
    PIPELINES.iter().map(|(n, _)| (*n, source(n))).collect()
}

/// The view-layout functions alone, for the compute test that checks them against the CPU.
pub fn views_include() -> &'static str {
    VIEWS_INC
}
