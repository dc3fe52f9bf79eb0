//! Reading a scenario file: RON text → a validated `Scenario`, or an error that names the
//! file, the line and column, and the field.

use super::Scenario;
use std::path::{Path, PathBuf};

/// Scenario files larger than this are refused before parsing. RON parses at about 8 MB/s
/// here, so 4 MiB keeps `sylva check` within a second for any scenario; it holds the most
/// keyframes a list may have (50,000, about 70 bytes each written tightly).
pub const MAX_SCENARIO_BYTES: u64 = 4 << 20;
/// Mesh files larger than this are refused before they are read (4 M triangles, the most a
/// species may have, take about 250 MiB of OBJ text).
pub const MAX_MESH_BYTES: u64 = 512 << 20;

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file itself could not be read.
    #[error("{path}: cannot read the scenario: {source}", path = .path.display())]
    Read {
        /// The scenario file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The scenario file is larger than any scenario should be.
    #[error("{path}: the scenario is {bytes} bytes, more than the {MAX_SCENARIO_BYTES} allowed", path = .path.display())]
    TooLarge {
        /// The scenario file.
        path: PathBuf,
        /// Its size.
        bytes: u64,
    },
    /// A RON syntax error, a wrong type, an unknown or missing field, or a value out of range.
    #[error("{path}:{line}:{col}: field `{field}`: {message}", path = .path.display())]
    Invalid {
        /// The scenario file.
        path: PathBuf,
        /// 1-based line of the offending text.
        line: usize,
        /// 1-based column of the offending text.
        col: usize,
        /// Dotted path of the field, e.g. `terrain.size_m`; `.` for the top level.
        field: String,
        /// What is wrong, and what is allowed.
        message: String,
    },
    /// A file the scenario refers to exists but is not what the field needs.
    #[error("{path}:{line}:{col}: field `{field}`: {file}: {message}", path = .path.display(), file = .file.display())]
    BadFile {
        /// The scenario file.
        path: PathBuf,
        /// 1-based line where the file name is written (0 when it cannot be found).
        line: usize,
        /// 1-based column where the file name is written.
        col: usize,
        /// Dotted path of the field.
        field: String,
        /// The file, resolved against the scenario's folder.
        file: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A row or the header of a flight track is wrong; the place is in the track file.
    #[error("{file}:{line}:{col}: column `{column}`: {message} (the track of {path}, field `flythrough.path`)", path = .path.display(), file = .file.display())]
    Track {
        /// The scenario file.
        path: PathBuf,
        /// The track file, resolved against the scenario's folder.
        file: PathBuf,
        /// 1-based line of the track file.
        line: usize,
        /// 1-based column of the track file.
        col: usize,
        /// The CSV column's name (`header` or `row` for the line as a whole).
        column: String,
        /// What is wrong, and what is allowed.
        message: String,
    },
    /// A file the scenario refers to does not exist or is not a file.
    #[error("{path}:{line}:{col}: field `{field}`: file {file} not found", path = .path.display(), file = .file.display())]
    MissingFile {
        /// The scenario file.
        path: PathBuf,
        /// 1-based line where the file name is written (0 when it cannot be found).
        line: usize,
        /// 1-based column where the file name is written.
        col: usize,
        /// Dotted path of the field.
        field: String,
        /// The missing file, resolved against the scenario's folder.
        file: PathBuf,
    },
}

/// Loads, validates and resolves a scenario file. Referenced paths are resolved against the
/// scenario's folder and checked to exist; the name defaults to the file stem. Its work is
/// estimated and held within the limits (see `estimate`).
pub fn load_file(path: &Path) -> Result<Scenario, ScenarioError> {
    load_estimated(path).map(|(scenario, _)| scenario)
}

/// [`load_file`], with the scenario's work estimate.
pub fn load_estimated(path: &Path) -> Result<(Scenario, super::WorkEstimate), ScenarioError> {
    let read_err = |source| ScenarioError::Read { path: path.to_owned(), source };
    let bytes = std::fs::metadata(path).map_err(read_err)?.len();
    if bytes > MAX_SCENARIO_BYTES {
        return Err(ScenarioError::TooLarge { path: path.to_owned(), bytes });
    }
    let text = std::fs::read_to_string(path).map_err(read_err)?;
    let mut scenario = load_str(&text, path)?;
    if scenario.name.is_empty() {
        scenario.name = path
            .file_stem()
            .map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let written = scenario.terrain.heightmap.clone();
    let resolved = base.join(&written);
    let (line, col) = locate_string(&text, &written.to_string_lossy()).unwrap_or((0, 0));
    let field = "terrain.heightmap".to_owned();
    if !resolved.is_file() {
        return Err(ScenarioError::MissingFile { path: path.to_owned(), line, col, field, file: resolved });
    }
    let mut facts = super::FileFacts::default();
    match probe_heightmap(&resolved) {
        Ok(size) => facts.heightmap = Some(size),
        Err(message) => return Err(ScenarioError::BadFile { path: path.to_owned(), line, col, field, file: resolved, message }),
    }
    scenario.terrain.heightmap = resolved;
    if let Some(written) = scenario.flythrough.path.clone() {
        let (keys, resolved) = read_track(&scenario, &written, base, &text, path)?;
        scenario.flythrough.keyframes = keys;
        scenario.flythrough.path = Some(resolved);
    }
    for (k, species) in scenario.species.iter_mut().enumerate() {
        let mut mesh_facts = None;
        if let super::ModelDesc::Mesh { path: mesh, .. } = &mut species.model {
            let named = NamedFile { scenario: path, text: &text, written: mesh, field: format!("species[{k}].model.path") };
            let (resolved, obj) = named.read(base, MAX_MESH_BYTES, "a mesh")?;
            mesh_facts = Some(super::estimate::count_obj(&obj));
            *mesh = resolved;
        }
        facts.meshes.push(mesh_facts);
    }
    let estimate = within_limits(&scenario, &facts, &text, path)?;
    for (k, layer) in scenario.forest.iter_mut().enumerate() {
        if let Some(mask) = &mut layer.mask {
            let resolved = base.join(&*mask);
            let (line, col) = locate_string(&text, &mask.to_string_lossy()).unwrap_or((0, 0));
            let field = format!("forest[{k}].mask");
            if !resolved.is_file() {
                return Err(ScenarioError::MissingFile { path: path.to_owned(), line, col, field, file: resolved });
            }
            *mask = resolved;
        }
    }
    Ok((scenario, estimate))
}

/// A file the scenario names: where it is written in the scenario's text, and in which field.
struct NamedFile<'a> {
    /// The scenario file.
    scenario: &'a Path,
    /// The scenario's text.
    text: &'a str,
    /// The file's name as the scenario writes it.
    written: &'a Path,
    /// Dotted path of the field.
    field: String,
}

impl NamedFile<'_> {
    /// The error `message` about the file `resolved`, at the line and column of its name.
    fn bad(&self, resolved: &Path, message: String) -> ScenarioError {
        let (line, col) = locate_string(self.text, &self.written.to_string_lossy()).unwrap_or((0, 0));
        ScenarioError::BadFile { path: self.scenario.to_owned(), line, col, field: self.field.clone(), file: resolved.to_owned(), message }
    }

    /// The file resolved against `base`, and its bytes: refused when missing or larger than
    /// `max_bytes`, the most `what` (e.g. "a mesh") may have.
    fn read(&self, base: &Path, max_bytes: u64, what: &str) -> Result<(PathBuf, Vec<u8>), ScenarioError> {
        let resolved = base.join(self.written);
        if !resolved.is_file() {
            let (line, col) = locate_string(self.text, &self.written.to_string_lossy()).unwrap_or((0, 0));
            return Err(ScenarioError::MissingFile { path: self.scenario.to_owned(), line, col, field: self.field.clone(), file: resolved });
        }
        let bytes = std::fs::metadata(&resolved).map_err(|e| self.bad(&resolved, e.to_string()))?.len();
        if bytes > max_bytes {
            return Err(self.bad(&resolved, format!("{bytes} bytes, more than the {max_bytes} {what} may have")));
        }
        let contents = std::fs::read(&resolved).map_err(|e| self.bad(&resolved, e.to_string()))?;
        Ok((resolved, contents))
    }
}

/// The keyframes of the flight track `written` (as the scenario names it), and its resolved path.
fn read_track(scenario: &Scenario, written: &Path, base: &Path, text: &str, path: &Path) -> Result<(Vec<super::CameraKeyframe>, PathBuf), ScenarioError> {
    use super::track;
    let named = NamedFile { scenario: path, text, written, field: "flythrough.path".to_owned() };
    let (resolved, bytes) = named.read(base, track::MAX_TRACK_BYTES, "a track")?;
    let csv = String::from_utf8(bytes).map_err(|e| named.bad(&resolved, format!("not a text file: {e}")))?;
    let geo = crate::geo::GeoFrame::of_terrain(&scenario.terrain);
    let keys = track::parse(&csv, geo.as_ref(), scenario.flythrough.max_gap_s).map_err(|e| ScenarioError::Track {
        path: path.to_owned(),
        file: resolved.clone(),
        line: e.line,
        col: e.col,
        column: e.column,
        message: e.message,
    })?;
    Ok((keys, resolved))
}

/// Checks that span fields: unique species names, trees naming existing species, and bounds
/// on counts and light field sizes.
fn check_references(scenario: &Scenario, text: &str, path: &Path) -> Result<(), ScenarioError> {
    // `nth`: which occurrence of `needle` in the text the field is (0 for the first).
    let invalid_at = |needle: &str, nth: usize, field: String, message: String| {
        let (line, col) = locate_nth(text, needle, nth).unwrap_or((0, 0));
        ScenarioError::Invalid { path: path.to_owned(), line, col, field, message }
    };
    let invalid = |needle: &str, field: String, message: String| {
        let (line, col) = locate_word(text, needle).unwrap_or((0, 0));
        ScenarioError::Invalid { path: path.to_owned(), line, col, field, message }
    };
    if scenario.species.len() > super::MAX_SPECIES {
        return Err(invalid("species:", "species".into(), format!("at most {} species, got {}", super::MAX_SPECIES, scenario.species.len())));
    }
    if scenario.trees.len() > super::MAX_TREES {
        return Err(invalid("trees:", "trees".into(), format!("at most {} trees, got {}", super::MAX_TREES, scenario.trees.len())));
    }
    for (k, s) in scenario.species.iter().enumerate() {
        if s.name.is_empty() || scenario.species[..k].iter().any(|o| o.name == s.name) {
            let earlier = scenario.species[..k].iter().filter(|o| o.name == s.name).count();
            return Err(invalid_at(&format!("\"{}\"", s.name), earlier, format!("species[{k}].name"), format!("species names must be unique and not empty, got {:?}", s.name)));
        }
    }
    for (k, t) in scenario.trees.iter().enumerate() {
        if !scenario.species.iter().any(|s| s.name == t.species) {
            let known: Vec<&str> = scenario.species.iter().map(|s| s.name.as_str()).collect();
            let earlier = scenario.trees[..k].iter().filter(|o| o.species == t.species).count();
            return Err(invalid_at(&format!("\"{}\"", t.species), earlier, format!("trees[{k}].species"), format!("no species named {:?}; declared: {known:?}", t.species)));
        }
    }
    for (k, layer) in scenario.forest.iter().enumerate() {
        if !scenario.species.iter().any(|s| s.name == layer.species) {
            let earlier = scenario.forest[..k].iter().filter(|o| o.species == layer.species).count();
            return Err(invalid_at(&format!("\"{}\"", layer.species), earlier, format!("forest[{k}].species"), format!("no species named {:?}", layer.species)));
        }
    }
    let f = &scenario.flythrough;
    match (f.keyframes.is_empty(), f.path.is_some()) {
        (true, false) => return Err(invalid("flythrough:", "flythrough".into(), "give camera keyframes, (keyframes: [...]), or a recorded flight, Track(path: \"flight.csv\")".into())),
        (false, true) => return Err(invalid("path:", "flythrough.path".into(), "give keyframes or a track's path, not both".into())),
        _ => {}
    }
    if let super::SunDesc::Geographic { lat_deg, lon_deg, .. } = &scenario.sun {
        match (lat_deg, lon_deg) {
            (Some(_), None) | (None, Some(_)) => return Err(invalid("Geographic", "sun".into(), "give both lat_deg and lon_deg, or neither to follow the camera".into())),
            (None, None) if scenario.terrain.geo.is_none() => return Err(invalid("Geographic", "sun".into(), "a sun without lat_deg and lon_deg follows the camera, which needs terrain.geo: the heightmap's place on the Earth".into())),
            _ => {}
        }
    }
    let streamed = streamed_trees(scenario);
    if streamed > super::MAX_STREAMED_TREES {
        // Point at the distance if the scenario sets it, else at the forest.
        let (needle, field) = match locate_word(text, "forest_distance_m") {
            Some(_) => ("forest_distance_m", "render.forest_distance_m"),
            None => ("forest:", "forest"),
        };
        return Err(invalid(needle, field.into(), format!(
            "the forest around the camera would hold up to {streamed:.0} trees ({:.0} m of forest distance at {:.0} trees/ha in all), more than the {} sylva streams: lower forest_distance_m or the densities",
            scenario.render.forest_distance_m,
            scenario.forest.iter().map(|l| l.density_per_ha).sum::<f64>(),
            super::MAX_STREAMED_TREES
        )));
    }
    let lf = &scenario.lightfield;
    let views = u64::from(2 * lf.views_n * (lf.views_n + 1) + 1);
    let texels = views * u64::from(lf.view_resolution).pow(2);
    if texels > super::MAX_LIGHTFIELD_TEXELS {
        return Err(invalid("lightfield:", "lightfield".into(), format!(
            "{views} views of {r}×{r} texels are {texels} texels per species, more than the {} allowed: lower views_n or view_resolution",
            super::MAX_LIGHTFIELD_TEXELS, r = lf.view_resolution
        )));
    }
    // What the text alone tells: the files' share is added by `load_file`.
    within_limits(scenario, &super::FileFacts::default(), text, path).map(drop)
}

/// The scenario's work estimate within the totals' limits (see `estimate`), or the error at
/// the field that tips it.
fn within_limits(scenario: &Scenario, facts: &super::FileFacts, text: &str, path: &Path) -> Result<super::WorkEstimate, ScenarioError> {
    let estimate = super::WorkEstimate::of(scenario, facts);
    estimate.limits().map_err(|over| {
        let (line, col) = locate_nth(text, &over.needle.0, over.needle.1).unwrap_or((0, 0));
        ScenarioError::Invalid { path: path.to_owned(), line, col, field: over.field, message: over.message }
    })?;
    Ok(estimate)
}

/// The most scattered trees the tile cache can hold at once: the densities over the area of
/// the tiles kept (within 1.5× the forest distance, plus a tile diagonal), at most the terrain.
pub(super) fn streamed_trees(scenario: &Scenario) -> f64 {
    let distance = scenario.render.forest_distance_m;
    if distance <= 0.0 || scenario.forest.is_empty() {
        return 0.0;
    }
    let kept = 1.5 * distance + crate::forest::scatter::TILE_M * std::f64::consts::SQRT_2;
    let (w, h) = scenario.terrain.size_m;
    let area_m2 = (std::f64::consts::PI * kept * kept).min(w * h);
    scenario.forest.iter().map(|l| l.density_per_ha / 10_000.0).sum::<f64>() * area_m2
}

/// 1-based line and column of the first occurrence of `word` in `text` outside `//` comments.
fn locate_word(text: &str, word: &str) -> Option<(usize, usize)> {
    locate_nth(text, word, 0)
}

/// 1-based line and column of occurrence `nth` (0-based) of `word` outside `//` comments.
fn locate_nth(text: &str, word: &str, nth: usize) -> Option<(usize, usize)> {
    let in_comment = |at: usize| text[..at].rsplit('\n').next().is_some_and(|line| line.contains("//"));
    let offset = text.match_indices(word).map(|(i, _)| i).filter(|&i| !in_comment(i)).nth(nth)?;
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    Some((line, col))
}

/// Parses and validates scenario text. `path` is only used in error messages; referenced files
/// are neither resolved nor checked.
pub fn load_str(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    let invalid = |line, col, field: String, message: String| ScenarioError::Invalid {
        path: path.to_owned(),
        line,
        col,
        field,
        message,
    };
    let options = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let mut de = ron::Deserializer::from_str_with_options(text, &options).map_err(|e| {
        invalid(e.span.start.line, e.span.start.col, ".".into(), e.code.to_string())
    })?;
    let scenario: Scenario = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        let spanned = de.span_error(e.into_inner());
        invalid(spanned.span.start.line, spanned.span.start.col, field, spanned.code.to_string())
    })?;
    de.end().map_err(|e| {
        let spanned = de.span_error(e);
        invalid(spanned.span.start.line, spanned.span.start.col, ".".into(), spanned.code.to_string())
    })?;
    check_references(&scenario, text, path)?;
    Ok(scenario)
}

/// Checks from its header alone that a heightmap is a 16-bit greyscale PNG of a size sylva
/// accepts (the samples are decoded later, when the scene is built); returns its size.
fn probe_heightmap(file: &Path) -> Result<(u32, u32), String> {
    use image::ImageDecoder;
    let reader = image::ImageReader::open(file).map_err(|e| e.to_string())?;
    let reader = reader.with_guessed_format().map_err(|e| e.to_string())?;
    if reader.format() != Some(image::ImageFormat::Png) {
        return Err("not a PNG image; heightmaps are 16-bit greyscale PNGs".into());
    }
    let decoder = reader.into_decoder().map_err(|e| format!("unreadable PNG: {e}"))?;
    let (w, h) = decoder.dimensions();
    let limit = crate::terrain::MAX_HEIGHTMAP_SIDE;
    if w > limit || h > limit {
        return Err(format!("{w}×{h} samples, more than {limit} on a side"));
    }
    if decoder.color_type() != image::ColorType::L16 {
        return Err(format!("{:?} samples; heightmaps must be 16-bit greyscale (L16)", decoder.color_type()));
    }
    Ok((w, h))
}

/// 1-based line and column of the first string literal `"value"` in `text`.
fn locate_string(text: &str, value: &str) -> Option<(usize, usize)> {
    locate_word(text, &format!("\"{value}\""))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"(
        terrain: (heightmap: "h.png", size_m: (1000, 1000), height_range_m: (0, 100)),
        sun: Keyframes([(t: 0, azimuth_deg: 180, elevation_deg: 45)]),
        flythrough: (keyframes: [(t: 0, position: (0, 0, 500), look: Angles(heading_deg: 0, pitch_deg: -10))]),
    )"#;

    fn err(text: &str) -> ScenarioError {
        load_str(text, Path::new("s.ron")).expect_err("should be rejected")
    }

    #[test]
    fn minimal_scenario_gets_defaults() {
        let s = load_str(MINIMAL, Path::new("s.ron")).unwrap();
        assert_eq!(s.render.size, (1280, 720));
        assert!((s.flythrough.dt_s - 1.0 / 60.0).abs() < 1e-15);
        assert_eq!(s.terrain.chunk_cells, 32);
        assert_eq!(s.flythrough.frame_count(), 1);
    }

    #[test]
    fn frame_count_covers_duration_inclusive() {
        let text = MINIMAL.replace("(keyframes:", "(dt_s: 0.1, duration_s: 2.0, keyframes:");
        let s = load_str(&text, Path::new("s.ron")).unwrap();
        assert_eq!(s.flythrough.frame_count(), 21);
    }

    #[test]
    fn nan_is_reported_with_field_and_position() {
        let text = MINIMAL.replace("size_m: (1000, 1000)", "size_m: (NaN, 1000)");
        match err(&text) {
            ScenarioError::Invalid { line, field, message, .. } => {
                assert_eq!(line, 2);
                assert_eq!(field, "terrain.size_m");
                assert!(message.contains("finite"), "{message}");
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn unknown_field_is_named() {
        let text = MINIMAL.replace("height_range_m", "hieght_range_m");
        let msg = err(&text).to_string();
        assert!(msg.starts_with("s.ron:2:"), "{msg}");
        assert!(msg.contains("hieght_range_m"), "{msg}");
    }

    #[test]
    fn locate_string_finds_line_and_column() {
        assert_eq!(locate_string("a\n  b: \"x.png\"", "x.png"), Some((2, 6)));
        assert_eq!(locate_string("nothing", "x.png"), None);
    }
}
