//! WGSL sources, composed from the files in `shaders/`: each pipeline's file is prefixed with
//! the shared `frame.inc.wgsl` (and the tree pipelines' with `views.inc.wgsl` and
//! `lightfield.inc.wgsl`; the impostors' is followed by their reconstructions',
//! `reconstruct.inc.wgsl`, and their cards', `cards.inc.wgsl`). The
//! files are built into the binary; the viewer can read them from a folder instead, to
//! hot-reload them.

use std::path::Path;

/// Every shader file with its built-in text; the pipelines are the files without `.inc`.
const FILES: [(&str, &str); 9] = [
    ("frame.inc.wgsl", include_str!("../../shaders/frame.inc.wgsl")),
    ("views.inc.wgsl", include_str!("../../shaders/views.inc.wgsl")),
    ("lightfield.inc.wgsl", include_str!("../../shaders/lightfield.inc.wgsl")),
    ("sky.wgsl", include_str!("../../shaders/sky.wgsl")),
    ("terrain.wgsl", include_str!("../../shaders/terrain.wgsl")),
    ("tree_mesh.wgsl", include_str!("../../shaders/tree_mesh.wgsl")),
    ("impostor.wgsl", include_str!("../../shaders/impostor.wgsl")),
    ("reconstruct.inc.wgsl", include_str!("../../shaders/reconstruct.inc.wgsl")),
    ("cards.inc.wgsl", include_str!("../../shaders/cards.inc.wgsl")),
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

    /// The files pipeline `name` is composed of, in order.
    ///
    /// # Panics
    /// If `name` is not one of sylva's pipelines (a programming error).
    fn parts(&self, name: &str) -> Vec<(&'static str, &str)> {
        let file = FILES.iter().map(|(n, _)| *n).find(|n| n.strip_suffix(".wgsl") == Some(name)).filter(|_| PIPELINES.contains(&name));
        let file = file.unwrap_or_else(|| panic!("no shader {name}"));
        let mut files = vec!["frame.inc.wgsl"];
        if name == "impostor" || name == "tree_mesh" {
            files.extend(["views.inc.wgsl", "lightfield.inc.wgsl"]);
        }
        files.push(file);
        if name == "impostor" {
            files.extend(["reconstruct.inc.wgsl", "cards.inc.wgsl"]);
        }
        files.into_iter().map(|f| (f, self.text(f))).collect()
    }

    /// The composed source of pipeline `name`: its files joined by newlines.
    pub fn source(&self, name: &str) -> String {
        self.parts(name).iter().map(|(_, t)| *t).collect::<Vec<_>>().join("\n")
    }

    /// The file and line of line `line` (1-based) of pipeline `name`'s composed source.
    pub fn locate(&self, name: &str, line: usize) -> (&'static str, usize) {
        let mut first = 1;
        let parts = self.parts(name);
        for (i, (file, text)) in parts.iter().enumerate() {
            let lines = text.matches('\n').count() + 1;
            if line < first + lines || i + 1 == parts.len() {
                return (file, line + 1 - first);
            }
            first += lines;
        }
        unreachable!("a pipeline has at least one file")
    }

    /// Rewrites the composed-source positions (`wgsl:LINE:COL`, or `NAME:LINE:COL` from the
    /// validator) in a validation message of the pipeline it names (`label = 'NAME'`) as
    /// positions in the shader files.
    pub fn locate_in_message(&self, message: &str) -> String {
        let Some(name) = message.split("label = '").nth(1).and_then(|r| r.split('\'').next()).filter(|n| PIPELINES.contains(n)) else {
            return message.to_owned();
        };
        let mapped: Vec<String> = message.lines().map(|line| self.locate_line(name, line)).collect();
        mapped.join("\n")
    }

    /// One line of a validation message with its `wgsl:LINE:COL` positions and its source
    /// gutter (`123 │`) in file lines.
    fn locate_line(&self, name: &str, line: &str) -> String {
        let gutter = line.trim_start().split_once(" │").and_then(|(n, _)| n.parse::<usize>().ok());
        let line = match gutter {
            Some(n) => {
                let at = line.find(|c: char| c.is_ascii_digit()).unwrap_or(0);
                let width = line[at..].find(' ').unwrap_or(0);
                format!("{}{:>width$}{}", &line[..at], self.locate(name, n).1, &line[at + width..])
            }
            None => line.to_owned(),
        };
        // The WGSL parser names the source `wgsl`; the validator names it after the module's label.
        let markers = ["wgsl:".to_owned(), format!("{name}:")];
        let next = |rest: &str| markers.iter().filter_map(|m| rest.find(m.as_str()).map(|at| (at, m.len()))).min();
        let mut out = String::with_capacity(line.len());
        let mut rest = line.as_str();
        while let Some((at, len)) = next(rest) {
            out.push_str(&rest[..at]);
            let after = &rest[at + len..];
            let digits = after.find(|c: char| !c.is_ascii_digit()).unwrap_or(after.len());
            let word_starts = rest[..at].chars().next_back().is_none_or(|c| !c.is_alphanumeric() && c != '_' && c != '.');
            match after[..digits].parse::<usize>() {
                Ok(n) if word_starts && after[digits..].starts_with(':') => {
                    let (file, file_line) = self.locate(name, n);
                    out.push_str(&format!("{file}:{file_line}"));
                    rest = &after[digits..];
                }
                _ => {
                    out.push_str(&rest[at..at + len]);
                    rest = after;
                }
            }
        }
        out.push_str(rest);
        out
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composed_lines_map_back_to_their_files() {
        let set = ShaderSet::built_in();
        let frame_lines = set.text("frame.inc.wgsl").matches('\n').count() + 1;
        assert_eq!(set.locate("sky", 1), ("frame.inc.wgsl", 1));
        assert_eq!(set.locate("sky", frame_lines), ("frame.inc.wgsl", frame_lines));
        assert_eq!(set.locate("sky", frame_lines + 3), ("sky.wgsl", 3));
        let source = set.source("sky");
        let line = source.lines().position(|l| l.contains("fn fs_main(")).unwrap() + 1;
        let in_file = set.text("sky.wgsl").lines().position(|l| l.contains("fn fs_main(")).unwrap() + 1;
        assert_eq!(set.locate("sky", line), ("sky.wgsl", in_file));
        // The parser's positions (`wgsl:`) and the validator's (the module's label).
        for source_name in ["wgsl", "sky"] {
            let message = format!("In Device::create_shader_module, label = 'sky'\n  ┌─ {source_name}:{line}:4\n{line} │ fn");
            assert_eq!(set.locate_in_message(&message), format!("In Device::create_shader_module, label = 'sky'\n  ┌─ sky.wgsl:{in_file}:4\n{in_file:>w$} │ fn", w = line.to_string().len()));
        }
        // A word that only ends in the label is no position.
        let message = "label = 'sky'\n  frame_sky:12:3 and sky.wgsl:4:1";
        assert_eq!(set.locate_in_message(message), message);
    }

    #[test]
    fn the_tree_pipelines_include_the_light_field_files() {
        let set = ShaderSet::built_in();
        let views_start = set.text("frame.inc.wgsl").matches('\n').count() + 2;
        assert_eq!(set.locate("impostor", views_start), ("views.inc.wgsl", 1));
        assert!(set.source("impostor").contains(set.text("lightfield.inc.wgsl")));
        assert!(set.source("impostor").ends_with(set.text("cards.inc.wgsl")));
        let line = set.source("impostor").lines().position(|l| l.contains("fn reconstruct_hybrid(")).unwrap() + 1;
        assert_eq!(set.locate("impostor", line).0, "reconstruct.inc.wgsl");
        let line = set.source("impostor").lines().position(|l| l.contains("fn vs_card_depth(")).unwrap() + 1;
        assert_eq!(set.locate("impostor", line).0, "cards.inc.wgsl");
    }
}
