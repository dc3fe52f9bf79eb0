//! The work a scenario asks for, estimated before any of it is done: triangles per species and
//! in all, the bake's texels and triangle-views, and the GPU memory of the textures, buffers,
//! shadow maps and frame targets. Every field of a scenario is bounded, but their product is
//! not: 64 species at the generator's largest settings are valid field by field and would take
//! an hour to bake. `limits` refuses what exceeds the documented totals, naming the field that
//! tips it.
//!
//! The figures come from the scenario and from the headers of the files it names (the
//! heightmap's size, an OBJ's face lines), never from generating a mesh, so that `sylva check`
//! answers at once for any scenario.

use super::{Crown, ModelDesc, ProceduralTree, Scenario};

/// Most triangles one species may have (an impostor exists to avoid such meshes).
pub const MAX_SPECIES_TRIANGLES: u64 = 4_000_000;
/// Most triangles of all species together: the meshes held in memory while the scene is built.
pub const MAX_TOTAL_TRIANGLES: u64 = 16_000_000;
/// Most triangle-views of the bakes together (Σ species' triangles × views): each view draws
/// the whole mesh. 2·10⁹ is about 80 s of baking on lavapipe with 2 cores.
pub const MAX_BAKE_TRIANGLE_VIEWS: u64 = 2_000_000_000;
/// Most GPU memory the scene may need, bytes (on lavapipe it is the process's own memory).
pub const MAX_GPU_BYTES: u64 = 4 << 30;

/// GPU bytes of a light-field texel: RGBA8 colour and Rg16Float (depth, δ), with mipmaps (4/3).
const LIGHTFIELD_TEXEL_BYTES: f64 = 8.0 * 4.0 / 3.0;
/// GPU bytes of a terrain sample: an R32Float height and an RGBA8 normal.
const TERRAIN_SAMPLE_BYTES: u64 = 8;
/// GPU bytes of a frame pixel: colour, depth-stencil (Depth32FloatStencil8 as 8), the
/// billboards' id target (Rgba32Uint) and the read-back row.
const FRAME_PIXEL_BYTES: u64 = 4 + 8 + 16 + 4;
/// GPU bytes of a tree instance (`TreeInstance`), counted twice: the drawn trees' lists and the
/// shadow casters'.
const INSTANCE_BYTES: u64 = 2 * 32;
/// GPU bytes of a mesh vertex (`TreeVertex`) and of a triangle's indices.
const VERTEX_BYTES: u64 = 40;
const TRIANGLE_BYTES: u64 = 12;
/// The shadow maps: 2 cascades × 2 layers of 1024² Depth32Float (`render::shadow`; a test
/// keeps the two in step).
pub(crate) const SHADOW_BYTES: u64 = 4 * 1024 * 1024 * 4;
/// The far forest's coverage map at its largest (RGBA8 with mipmaps).
const COVERAGE_BYTES: u64 = (crate::forest::canopy::MAX_SIDE * crate::forest::canopy::MAX_SIDE * 4 * 4 / 3) as u64;

/// What the files a scenario names hold, as far as the estimate needs them (read from their
/// headers when the scenario is loaded from a file; unknown for text alone).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileFacts {
    /// The heightmap's samples (width, height).
    pub heightmap: Option<(u32, u32)>,
    /// Per species, a mesh file's (triangles, vertices) from its face and vertex lines.
    pub meshes: Vec<Option<(u64, u64)>>,
}

/// One species' share.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeciesEstimate {
    /// Its name.
    pub name: String,
    /// Triangles of its model (a mesh file's when known, else 0).
    pub triangles: u64,
    /// Vertices of its model.
    pub vertices: u64,
    /// Texels of its light field (views × resolution²).
    pub bake_texels: u64,
}

/// GPU memory by what holds it, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpuMemory {
    /// Light-field textures with mipmaps.
    pub lightfields: u64,
    /// Tree meshes (baked, and drawn in geometry mode).
    pub meshes: u64,
    /// Terrain heights and normals.
    pub terrain: u64,
    /// Tree instance buffers at the most trees streamed and placed.
    pub instances: u64,
    /// Shadow maps and the far forest's coverage map.
    pub shadows_and_canopy: u64,
    /// Frame targets at the image size.
    pub frame: u64,
}

impl GpuMemory {
    /// All of it.
    pub fn total(&self) -> u64 {
        self.lightfields + self.meshes + self.terrain + self.instances + self.shadows_and_canopy + self.frame
    }
}

/// The work a scenario asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkEstimate {
    /// Per species, in the scenario's order.
    pub species: Vec<SpeciesEstimate>,
    /// Views per light field.
    pub views: u64,
    /// The heightmap's samples (width, height), when known.
    pub heightmap: Option<(u32, u32)>,
    /// Most trees in the tile cache around the camera, plus those placed one by one.
    pub trees: u64,
    /// GPU memory.
    pub gpu: GpuMemory,
}

/// A total over its limit: the field that tips it and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct OverLimit {
    /// Dotted field path, e.g. `species[3].model`.
    pub field: String,
    /// Which occurrence in the text the field is: (the word to find, its 0-based occurrence).
    pub needle: (String, usize),
    /// The estimate, the limit, and what lowers it.
    pub message: String,
}

/// Segments (12 triangles, 12 vertices each) and leaf cards (2 triangles, 4 vertices each) of
/// the tree `p` describes, counted as `forest::procedural::generate` builds it.
pub fn procedural_parts(p: &ProceduralTree) -> (u64, u64) {
    let (levels, b, n) = (u64::from(p.branch_levels), u64::from(p.branches), u64::from(p.leaves_per_branch));
    // Per branch of level l (1 = on the trunk), over its subtree: segments s(l), cards c(l).
    let (mut s, mut c) = (0u64, 0u64);
    match p.crown {
        Crown::Conifer => {
            // Every branch has needles; 2·branches whorls of 5 on the trunk; a tuft at the top.
            let children = (b / 2).max(2);
            for l in (1..=levels).rev() {
                (s, c) = if l == levels { (1, n) } else { (1 + children * s, n + children * c) };
            }
            (1 + 10 * b * s, n + 10 * b * c)
        }
        Crown::Broadleaf => {
            // Only the last level has leaves; `branches` limbs on the trunk.
            let children = b.min(8);
            for l in (1..=levels).rev() {
                (s, c) = if l == levels { (1, n) } else { (1 + children * s, children * c) };
            }
            (1 + b * s, b * c)
        }
    }
}

impl WorkEstimate {
    /// The estimate of `scenario`, with what is known of its files.
    pub fn of(scenario: &Scenario, facts: &FileFacts) -> Self {
        let lf = &scenario.lightfield;
        let views = u64::from(2 * lf.views_n * (lf.views_n + 1) + 1);
        let bake_texels = views * u64::from(lf.view_resolution).pow(2);
        let species: Vec<SpeciesEstimate> = scenario
            .species
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let (triangles, vertices) = match &s.model {
                    ModelDesc::Procedural(p) => {
                        let (segments, cards) = procedural_parts(p);
                        (12 * segments + 2 * cards, 12 * segments + 4 * cards)
                    }
                    ModelDesc::Mesh { .. } => facts.meshes.get(k).copied().flatten().unwrap_or((0, 0)),
                };
                SpeciesEstimate { name: s.name.clone(), triangles, vertices, bake_texels }
            })
            .collect();
        let trees = super::load::streamed_trees(scenario).ceil() as u64 + scenario.trees.len() as u64;
        let (w, h) = facts.heightmap.unwrap_or((0, 0));
        let gpu = GpuMemory {
            lightfields: (species.len() as f64 * bake_texels as f64 * LIGHTFIELD_TEXEL_BYTES) as u64,
            meshes: species.iter().map(|s| s.vertices * VERTEX_BYTES + s.triangles * TRIANGLE_BYTES).sum(),
            terrain: u64::from(w) * u64::from(h) * TERRAIN_SAMPLE_BYTES,
            instances: trees * INSTANCE_BYTES,
            shadows_and_canopy: SHADOW_BYTES + if scenario.forest.is_empty() { 0 } else { COVERAGE_BYTES },
            frame: u64::from(scenario.render.size.0) * u64::from(scenario.render.size.1) * FRAME_PIXEL_BYTES,
        };
        WorkEstimate { species, views, heightmap: facts.heightmap, trees, gpu }
    }

    /// Triangles of all species.
    pub fn total_triangles(&self) -> u64 {
        self.species.iter().map(|s| s.triangles).sum()
    }

    /// Σ triangles × views: the bakes' drawing work.
    pub fn bake_triangle_views(&self) -> u64 {
        self.total_triangles() * self.views
    }

    /// The first total over its limit, if any. Per species, then in all (the species whose
    /// share crosses the limit is named), then the GPU memory (its largest part is named).
    pub fn limits(&self) -> Result<(), OverLimit> {
        let species_field = |k: usize| (format!("species[{k}].model"), (format!("\"{}\"", self.species[k].name), 0));
        let mut triangles = 0u64;
        for (k, s) in self.species.iter().enumerate() {
            triangles += s.triangles;
            let over = if s.triangles > MAX_SPECIES_TRIANGLES {
                Some(format!("species {:?} would have about {} triangles, more than the {MAX_SPECIES_TRIANGLES} one species may have: lower branch_levels, branches or leaves_per_branch", s.name, s.triangles))
            } else if triangles > MAX_TOTAL_TRIANGLES {
                Some(format!("species 0 to {k} would have about {triangles} triangles in all, more than the {MAX_TOTAL_TRIANGLES} allowed: use fewer or simpler species"))
            } else if triangles * self.views > MAX_BAKE_TRIANGLE_VIEWS {
                Some(format!(
                    "baking species 0 to {k} would draw {triangles} triangles in each of {} views, {} triangle-views, more than the {MAX_BAKE_TRIANGLE_VIEWS} allowed: use fewer or simpler species, or a lower lightfield.views_n",
                    self.views,
                    triangles * self.views
                ))
            } else {
                None
            };
            if let Some(message) = over {
                let (field, needle) = species_field(k);
                return Err(OverLimit { field, needle, message });
            }
        }
        let g = &self.gpu;
        if g.total() > MAX_GPU_BYTES {
            let parts = [
                (g.lightfields, "lightfield", "lightfield:", "the light fields (lower lightfield.view_resolution or views_n, or use fewer species)"),
                (g.meshes, "species", "species:", "the tree meshes (use fewer or simpler species)"),
                (g.terrain, "terrain.heightmap", "heightmap:", "the terrain (use a smaller heightmap)"),
                (g.instances, "render.forest_distance_m", "forest_distance_m", "the tree instances (lower forest_distance_m or the densities)"),
                (g.frame, "render.size", "size:", "the frame targets (lower render.size)"),
            ];
            let (_, field, needle, what) = parts.iter().copied().max_by_key(|p| p.0).expect("parts");
            let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
            return Err(OverLimit {
                field: field.into(),
                needle: (needle.into(), 0),
                message: format!("the scene would need about {:.0} MiB of GPU memory, more than the {:.0} MiB allowed; most of it for {what}", mib(g.total()), mib(MAX_GPU_BYTES)),
            });
        }
        Ok(())
    }

    /// The lines `sylva check` prints.
    pub fn describe(&self) -> String {
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        let g = &self.gpu;
        let mut out = String::from("  estimates (limits in brackets)\n");
        for s in &self.species {
            out += &format!("    species {:<12} {:>10} triangles [{MAX_SPECIES_TRIANGLES}], light field {} texels\n", s.name, s.triangles, s.bake_texels);
        }
        out += &format!(
            "    all species   {:>10} triangles [{MAX_TOTAL_TRIANGLES}]; bake {} views, {} triangle-views [{MAX_BAKE_TRIANGLE_VIEWS}]\n",
            self.total_triangles(),
            self.views,
            self.bake_triangle_views()
        );
        out += &format!("    trees         {:>10} at most in memory (streamed and placed)\n", self.trees);
        out += &format!(
            "    GPU memory    {:>10.1} MiB [{:.0}]: light fields {:.1}, meshes {:.1}, terrain {:.1}, instances {:.1}, shadows and canopy {:.1}, frame {:.1}",
            mib(g.total()),
            mib(MAX_GPU_BYTES),
            mib(g.lightfields),
            mib(g.meshes),
            mib(g.terrain),
            mib(g.instances),
            mib(g.shadows_and_canopy),
            mib(g.frame)
        );
        out
    }
}

/// (triangles, vertices) of an OBJ file's text from its face and vertex lines, as a
/// triangulating loader makes them (a face of n corners is n − 2 triangles). The vertices are
/// the positions; a loader that splits them by texture coordinate makes more.
pub fn count_obj(bytes: &[u8]) -> (u64, u64) {
    let (mut triangles, mut vertices) = (0u64, 0u64);
    for line in bytes.split(|&b| b == b'\n') {
        let line = line.trim_ascii_start();
        match line {
            [b'f', b' ' | b'\t', rest @ ..] => {
                let corners = rest.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()).count() as u64;
                triangles += corners.saturating_sub(2);
            }
            [b'v', b' ' | b'\t', ..] => vertices += 1,
            _ => {}
        }
    }
    (triangles, vertices)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{load_str, ScenarioError};
    use std::path::Path;

    /// A scenario with `species` (RON species entries) and `extra` top-level fields.
    fn scenario_text(species: &[String], extra: &str) -> String {
        format!(
            r#"(
    terrain: (heightmap: "h.png", size_m: (1000, 1000), height_range_m: (0, 100)),
    sun: Keyframes([(t: 0, azimuth_deg: 180, elevation_deg: 45)]),
    flythrough: (keyframes: [(t: 0, position: (0, 0, 500), look: Angles(heading_deg: 0, pitch_deg: -10))]),
    species: [
{}
    ],
    {extra}
)"#,
            species.join(",\n")
        )
    }

    fn conifer(name: &str, levels: u32, branches: u32, leaves: u32) -> String {
        format!("        (name: \"{name}\", height_m: 20, model: Procedural((crown: Conifer, branch_levels: {levels}, branches: {branches}, leaves_per_branch: {leaves})))")
    }

    fn refused(text: &str) -> (usize, String, String) {
        match load_str(text, Path::new("s.ron")) {
            Err(ScenarioError::Invalid { line, field, message, .. }) => (line, field, message),
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn procedural_counts_are_the_generators_own() {
        for crown in [Crown::Conifer, Crown::Broadleaf] {
            for (levels, branches, leaves) in [(1, 2, 1), (2, 5, 10), (3, 6, 10), (3, 9, 3), (2, 16, 64), (4, 3, 2)] {
                let p = ProceduralTree { branch_levels: levels, branches, leaves_per_branch: leaves, ..ProceduralTree::new(crown, 3) };
                let model = crate::forest::procedural::generate(&p);
                let (segments, cards) = procedural_parts(&p);
                assert_eq!(
                    (12 * segments + 2 * cards, 12 * segments + 4 * cards),
                    (model.triangle_count() as u64, model.vertices.len() as u64),
                    "{crown:?} {levels} levels, {branches} branches, {leaves} leaves"
                );
            }
        }
    }

    #[test]
    fn obj_faces_count_as_triangle_fans() {
        let obj = b"# a quad and a triangle\nv 0 0 0\nv 1 0 0\n  v 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nf\t1 2 3\nfoo 1 2\nf 1 2\n";
        assert_eq!(count_obj(obj), (3, 4));
        assert_eq!(count_obj(b""), (0, 0));
    }

    #[test]
    fn light_field_memory_is_what_a_bake_of_that_size_holds() {
        let text = scenario_text(&[conifer("a", 2, 4, 4)], "lightfield: (views_n: 5, view_resolution: 64),");
        let scenario = load_str(&text, Path::new("s.ron")).unwrap();
        let e = WorkEstimate::of(&scenario, &FileFacts::default());
        let texels = (2 * 5 * 6 + 1) * 64 * 64;
        assert_eq!((e.views, e.species[0].bake_texels), (61, texels as u64));
        let bake = crate::lightfield::LightFieldBake {
            settings: crate::lightfield::BakeSettings { layout: crate::lightfield::ViewLayout { n: 5 }, resolution: 64, depth_bits: 16 },
            bounds: crate::forest::model::Bounds { center: glam::Vec3::ZERO, radius: 1.0 },
            color: vec![0; texels * 4],
            data: vec![0; texels * 2],
        };
        assert!(e.gpu.lightfields.abs_diff(bake.texture_bytes()) <= 1, "{} against {}", e.gpu.lightfields, bake.texture_bytes());
        assert_eq!(SHADOW_BYTES, crate::render::shadow_map_bytes());
    }

    #[test]
    fn one_species_at_the_generators_largest_is_refused_at_its_name() {
        let text = scenario_text(&[conifer("small", 2, 4, 4), conifer("huge", 4, 16, 64)], "");
        let (line, field, message) = refused(&text);
        assert_eq!((line, field.as_str()), (7, "species[1].model"));
        assert!(message.contains("13104140 triangles") && message.contains("branch_levels"), "{message}");
    }

    #[test]
    fn many_species_each_within_limits_are_refused_where_the_total_tips() {
        // 299,244 triangles each: at 181 views, 36 bake within 2·10⁹ triangle-views.
        let species: Vec<String> = (0..64).map(|k| conifer(&format!("s{k}"), 4, 8, 16)).collect();
        let (line, field, message) = refused(&scenario_text(&species, ""));
        assert_eq!((line, field.as_str()), (6 + 36, "species[36].model"), "{message}");
        assert!(message.contains("181 views"), "{message}");
        // At 13 views the bakes are cheap, and 53 fit under 16 M triangles: the 54th tips it.
        let (line, field, message) = refused(&scenario_text(&species, "lightfield: (views_n: 2),"));
        assert_eq!((line, field.as_str()), (6 + 53, "species[53].model"), "{message}");
        assert!(message.contains("in all"), "{message}");
        // At the most views, the bakes' triangle-views tip it sooner.
        let (_, field, message) = refused(&scenario_text(&species[..20], "lightfield: (views_n: 16, view_resolution: 16),"));
        assert_eq!(field, "species[12].model", "{message}");
        assert!(message.contains("545 views"), "{message}");
    }

    #[test]
    fn gpu_memory_over_the_limit_names_its_largest_part() {
        // 113 views at 512² is within the texels one species may have; 64 of them are 20 GiB.
        let species: Vec<String> = (0..64).map(|k| conifer(&format!("s{k}"), 1, 2, 1)).collect();
        let (_, field, message) = refused(&scenario_text(&species, "lightfield: (views_n: 7, view_resolution: 512),"));
        assert_eq!(field, "lightfield", "{message}");
        assert!(message.contains("GPU memory") && message.contains("light fields"), "{message}");
        // The largest frame alone fits.
        let ok = scenario_text(&species[..1], "render: (size: (8192, 8192)),");
        let scenario = load_str(&ok, Path::new("s.ron")).unwrap();
        let e = WorkEstimate::of(&scenario, &FileFacts { heightmap: Some((8192, 8192)), meshes: vec![None] });
        assert_eq!((e.gpu.frame, e.gpu.terrain), (8192 * 8192 * 32, 8192 * 8192 * 8));
        assert!(e.limits().is_ok());
    }
}
