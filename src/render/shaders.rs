//! WGSL sources, composed from the files in `shaders/`: each pipeline's file is prefixed with
//! the shared `frame.inc.wgsl` (and the tree pipelines' with `views.inc.wgsl` and
//! `lightfield.inc.wgsl`). The files are built into the binary; the viewer can read them from
//! a folder instead, to hot-reload them.

use std::path::Path;

/// Every shader file with its built-in text; the pipelines are the files without `.inc`.
const FILES: [(&str, &str); 7] = [
    ("frame.inc.wgsl", include_str!("../../shaders/frame.inc.wgsl")),
    ("views.inc.wgsl", include_str!("../../shaders/views.inc.wgsl")),
    ("lightfield.inc.wgsl", include_str!("../../shaders/lightfield.inc.wgsl")),
    ("sky.wgsl", include_str!("../../shaders/sky.wgsl")),
    ("terrain.wgsl", include_str!("../../shaders/terrain.wgsl")),
    ("tree_mesh.wgsl", include_str!("../../shaders/tree_mesh.wgsl")),
    ("impostor.wgsl", include_str!("../../shaders/impostor.wgsl")),
];

/// Pipeline names (each is `<name>.wgsl`).
const PIPELINES: [&str; 4] = ["sky", "terrain", "tree_mesh", "impostor"];

/// One version of every shader file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShaderSet {
    /// File name → text, in the order of `FILES`.
    texts: Vec<(&'static str, String)>,
}

impl Default for ShaderSet {
    fn default() -> Self {
        ShaderSet::built_in()
    }
}

impl ShaderSet {
    /// The shaders built into the binary.
    pub fn built_in() -> Self {
        ShaderSet { texts: FILES.iter().map(|(n, t)| (*n, (*t).to_owned())).collect() }
    }

    /// Reads every shader file from `dir` (a copy of sylva's `shaders/` folder).
    pub fn load_dir(dir: &Path) -> std::io::Result<Self> {
        let texts = FILES
            .iter()
            .map(|(n, _)| {
                let path = dir.join(n);
                std::fs::read_to_string(&path)
                    .map(|t| (*n, t))
                    .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
            })
            .collect::<std::io::Result<_>>()?;
        Ok(ShaderSet { texts })
    }

    /// The file names a shader folder must hold.
    pub fn file_names() -> impl Iterator<Item = &'static str> {
        FILES.iter().map(|(n, _)| *n)
    }

    fn text(&self, file: &str) -> &str {
        self.texts.iter().find(|(n, _)| *n == file).map(|(_, t)| t.as_str()).unwrap_or_default()
    }

    /// The composed source of pipeline `name`.
    ///
    /// # Panics
    /// If `name` is not one of sylva's pipelines (a programming error).
    pub fn source(&self, name: &str) -> String {
        assert!(PIPELINES.contains(&name), "no shader {name}");
        let trees = if name == "impostor" || name == "tree_mesh" {
            format!("{}\n{}", self.text("views.inc.wgsl"), self.text("lightfield.inc.wgsl"))
        } else {
            String::new()
        };
        format!("{}\n{trees}\n{}", self.text("frame.inc.wgsl"), self.text(&format!("{name}.wgsl")))
    }
}

/// The composed built-in source of pipeline `name` (see [`ShaderSet::source`]).
pub fn source(name: &str) -> String {
    ShaderSet::built_in().source(name)
}

/// Every pipeline's built-in source with its name, for validation in tests.
pub fn all() -> Vec<(&'static str, String)> {
    let set = ShaderSet::built_in();
    PIPELINES.iter().map(|n| (*n, set.source(n))).collect()
}

/// The view-layout functions alone, for the compute test that checks them against the CPU.
pub fn views_include() -> &'static str {
    FILES[1].1
}
