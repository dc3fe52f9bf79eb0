//! What a new version of a scenario changes against the last good one, so that a reload
//! rebuilds only that: a sun or lighting edit touches uniforms only, a density edit
//! re-scatters, a species edit re-bakes that species, a terrain edit rebuilds the terrain and
//! re-scatters. CPU-pure: the hosts apply the result to the scene and the renderer.

use crate::scenario::{ModelDesc, Scenario};
use std::path::{Path, PathBuf};

/// The parts of a scene a reload rebuilds. Every flag implies the work named beside it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Changes {
    /// The sun's path: frame uniforms only.
    pub sun: bool,
    /// Render settings (exposure, haze, tree light, distances, impostor parameters, tree mode):
    /// frame and species uniforms; a new tree mode builds its pipeline once.
    pub settings: bool,
    /// The flythrough: the camera path only.
    pub camera: bool,
    /// The terrain (its description or its heightmap file): terrain buffers rebuilt, the
    /// forest re-scattered and the placed trees set on the new ground.
    pub terrain: bool,
    /// The forest layers (or their masks): the forest is re-scattered.
    pub scatter: bool,
    /// The trees placed one by one.
    pub placed_trees: bool,
    /// Species whose model changed (their description or mesh file), by index: each is
    /// rebuilt and re-baked alone.
    pub species: Vec<usize>,
    /// Species were added, removed, renamed or reordered, or the light field settings
    /// changed: every species is rebuilt (unchanged bakes come from the cache) and the forest
    /// pass is made anew.
    pub species_list: bool,
}

impl Changes {
    /// What turning `old` into `new` changes; `touched` are files the watcher saw written
    /// (resolved paths as in a loaded scenario: referenced files whose text did not change in
    /// the scenario may still have new contents).
    pub fn between(old: &Scenario, new: &Scenario, touched: &[PathBuf]) -> Changes {
        let touches = |p: &Path| touched.iter().any(|t| same_file(t, p));
        let names = |s: &Scenario| s.species.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
        let species_list = names(old) != names(new) || old.lightfield != new.lightfield;
        let species: Vec<usize> = if species_list {
            Vec::new()
        } else {
            (0..new.species.len())
                .filter(|&k| old.species[k] != new.species[k] || mesh_path(new, k).is_some_and(touches))
                .collect()
        };
        // A species' height scales the trees it grows, scattered or placed.
        let heights_changed = species_list || species.iter().any(|&k| old.species[k].height_m != new.species[k].height_m);
        let terrain = old.terrain != new.terrain || touches(&new.terrain.heightmap);
        let masks_touched = new.forest.iter().filter_map(|l| l.mask.as_deref()).any(touches);
        Changes {
            sun: old.sun != new.sun,
            settings: old.render != new.render,
            camera: old.flythrough != new.flythrough,
            scatter: terrain || heights_changed || old.forest != new.forest || masks_touched,
            placed_trees: terrain || heights_changed || old.trees != new.trees,
            terrain,
            species,
            species_list,
        }
    }

    /// Whether nothing needs rebuilding.
    pub fn is_empty(&self) -> bool {
        *self == Changes::default()
    }

    /// What is rebuilt, in words, for the log: "uniforms", "camera path", "terrain",
    /// "scatter", "placed trees", "bake `<species>`", "all species".
    pub fn rebuilt(&self, new: &Scenario) -> Vec<String> {
        let mut out = Vec::new();
        if self.sun || self.settings {
            out.push("uniforms".to_owned());
        }
        if self.camera {
            out.push("camera path".to_owned());
        }
        if self.terrain {
            out.push("terrain".to_owned());
        }
        if self.scatter {
            out.push("scatter".to_owned());
        }
        if self.placed_trees {
            out.push("placed trees".to_owned());
        }
        if self.species_list {
            out.push("all species".to_owned());
        }
        out.extend(self.species.iter().map(|&k| format!("bake {}", new.species[k].name)));
        out
    }
}

/// The mesh file of species `k`, if it has one.
pub fn mesh_path(scenario: &Scenario, k: usize) -> Option<&Path> {
    match &scenario.species[k].model {
        ModelDesc::Mesh { path, .. } => Some(path),
        ModelDesc::Procedural(_) => None,
    }
}

/// Every file a loaded scenario names: the scenario itself, its heightmap, flight track, masks
/// and meshes
/// (a mesh's own materials and textures are listed by `forest::obj::companion_files`).
pub fn referenced_files(scenario_path: &Path, scenario: &Scenario) -> Vec<PathBuf> {
    let mut files = vec![scenario_path.to_owned(), scenario.terrain.heightmap.clone()];
    files.extend(scenario.forest.iter().filter_map(|l| l.mask.clone()));
    files.extend(scenario.flythrough.path.clone());
    files.extend((0..scenario.species.len()).filter_map(|k| mesh_path(scenario, k).map(Path::to_owned)));
    files.sort();
    files.dedup();
    files
}

/// Whether two paths name the same file (compared as written, then as resolved).
pub fn same_file(a: &Path, b: &Path) -> bool {
    a == b || matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::load_str;

    const BASE: &str = r#"Scenario(
        terrain: (heightmap: "h.png", size_m: (1000.0, 1000.0), height_range_m: (0.0, 100.0)),
        sun: Keyframes([(t: 0.0, azimuth_deg: 180.0, elevation_deg: 40.0)]),
        flythrough: (dt_s: 0.5, keyframes: [
            (t: 0.0, position: (0.0, 0.0, 200.0), look: At((0.0, 100.0, 0.0))),
            (t: 1.0, position: (10.0, 0.0, 200.0), look: At((0.0, 100.0, 0.0))),
        ]),
        species: [
            (name: "oak", height_m: 12.0, model: Procedural((crown: Broadleaf, seed: 1))),
            (name: "spruce", height_m: 20.0, model: Procedural((crown: Conifer, seed: 2))),
        ],
        forest: [(species: "oak", density_per_ha: 100.0)],
        trees: [(species: "spruce", position: (5.0, 5.0))],
    )"#;

    fn scenario(edit: impl Fn(&str) -> String) -> Scenario {
        load_str(&edit(BASE), Path::new("test.ron")).expect("the test scenario is valid")
    }

    fn changes(edit: impl Fn(&str) -> String) -> Changes {
        Changes::between(&scenario(|s| s.to_owned()), &scenario(edit), &[])
    }

    #[test]
    fn the_same_scenario_changes_nothing() {
        assert!(changes(|s| s.replace("sun:", "   sun:")).is_empty());
    }

    #[test]
    fn a_sun_edit_touches_uniforms_only() {
        let c = changes(|s| s.replace("elevation_deg: 40.0", "elevation_deg: 10.0"));
        assert_eq!(c, Changes { sun: true, ..Default::default() });
        assert_eq!(c.rebuilt(&scenario(|s| s.to_owned())), ["uniforms"]);
    }

    #[test]
    fn a_density_edit_rescatters_only() {
        let c = changes(|s| s.replace("density_per_ha: 100.0", "density_per_ha: 300.0"));
        assert_eq!(c, Changes { scatter: true, ..Default::default() });
    }

    #[test]
    fn a_species_edit_rebakes_that_species_alone() {
        let c = changes(|s| s.replace("seed: 2", "seed: 3"));
        assert_eq!(c, Changes { species: vec![1], ..Default::default() });
        assert_eq!(c.rebuilt(&scenario(|s| s.to_owned())), ["bake spruce"]);
    }

    #[test]
    fn a_species_height_edit_also_moves_its_trees() {
        let c = changes(|s| s.replace("height_m: 12.0", "height_m: 14.0"));
        assert_eq!(c, Changes { species: vec![0], scatter: true, placed_trees: true, ..Default::default() });
    }

    #[test]
    fn a_terrain_edit_rebuilds_terrain_and_rescatters() {
        let c = changes(|s| s.replace("height_range_m: (0.0, 100.0)", "height_range_m: (0.0, 150.0)"));
        assert_eq!(c, Changes { terrain: true, scatter: true, placed_trees: true, ..Default::default() });
    }

    #[test]
    fn a_rewritten_heightmap_counts_as_a_terrain_edit() {
        let s = scenario(|s| s.to_owned());
        let c = Changes::between(&s, &s, std::slice::from_ref(&s.terrain.heightmap));
        assert_eq!(c, Changes { terrain: true, scatter: true, placed_trees: true, ..Default::default() });
        let c = Changes::between(&s, &s, &[PathBuf::from("elsewhere.png")]);
        assert!(c.is_empty());
    }

    #[test]
    fn a_rewritten_mesh_rebakes_its_species_and_a_rewritten_mask_rescatters() {
        let edit = |s: &str| {
            s.replace("model: Procedural((crown: Conifer, seed: 2))", "model: Mesh(path: \"spruce.obj\")")
                .replace("density_per_ha: 100.0)", "density_per_ha: 100.0, mask: Some(\"mask.png\"))")
        };
        let s = scenario(edit);
        let c = Changes::between(&s, &s, &[PathBuf::from("spruce.obj")]);
        assert_eq!(c, Changes { species: vec![1], ..Default::default() });
        let c = Changes::between(&s, &s, &[PathBuf::from("mask.png")]);
        assert_eq!(c, Changes { scatter: true, ..Default::default() });
        let files = referenced_files(Path::new("test.ron"), &s);
        assert_eq!(files, ["h.png", "mask.png", "spruce.obj", "test.ron"].map(PathBuf::from));
    }

    #[test]
    fn adding_a_species_rebuilds_the_list() {
        let c = changes(|s| s.replace("species: [", "species: [(name: \"birch\", height_m: 9.0, model: Procedural((crown: Broadleaf, seed: 9))),"));
        assert!(c.species_list && c.species.is_empty() && c.scatter && c.placed_trees);
    }

    #[test]
    fn render_and_camera_edits_are_told_apart() {
        let c = changes(|s| s.replace("dt_s: 0.5", "dt_s: 0.25"));
        assert_eq!(c, Changes { camera: true, ..Default::default() });
        let c = changes(|s| s.replace("trees: [", "render: (exposure: 1.5), trees: ["));
        assert_eq!(c, Changes { settings: true, ..Default::default() });
    }

    #[test]
    fn the_referenced_files_are_listed_once() {
        let s = scenario(|s| s.to_owned());
        let files = referenced_files(Path::new("test.ron"), &s);
        assert_eq!(files, [PathBuf::from("h.png"), PathBuf::from("test.ron")]);
    }
}
