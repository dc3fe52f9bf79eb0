//! A scene: a validated scenario turned into what the renderer draws from (loaded terrain,
//! sun and camera paths). Data flows one way: scenario → scene → frame.

use crate::camera::CameraPath;
use crate::forest::scatter::{DensityMask, ScatterLayer};
use crate::forest::{self, ModelError, TreeModel};
use crate::geo::GeoFrame;
use crate::lightfield::{BakeSettings, ViewLayout};
use crate::reload::Changes;
use crate::render::FrameInput;
use crate::scenario::{RenderDesc, Scenario};
use crate::sun::SunPath;
use crate::terrain::{HeightmapError, Terrain};
use glam::{DVec2, DVec3};

/// Why a scene could not be built from a valid scenario (a referenced file is bad).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The terrain's heightmap could not be loaded.
    #[error("field `terrain.heightmap`")]
    Heightmap(#[from] HeightmapError),
    /// A forest layer's density mask could not be loaded.
    #[error("field `forest[{index}].mask`: {message}")]
    Mask {
        /// Index of the layer.
        index: usize,
        /// What went wrong.
        message: String,
    },
    /// A species' mesh could not be loaded.
    #[error("field `species[{index}].model`")]
    Model {
        /// Index of the species.
        index: usize,
        /// What went wrong.
        #[source]
        source: ModelError,
    },
}

/// A species ready to draw: its model, normalised to height 1.
#[derive(Debug, Clone)]
pub struct Species {
    /// Name.
    pub name: String,
    /// Triangles, texture and self-occlusion.
    pub model: TreeModel,
    /// Files the model is read from besides the scenario's own reference (an OBJ's material
    /// libraries and textures), for the watcher.
    pub companion_files: Vec<std::path::PathBuf>,
}

/// One tree in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tree {
    /// Index into `Scene::species`.
    pub species: usize,
    /// World position of its base, on the terrain, metres.
    pub base: DVec3,
    /// Height, metres.
    pub height: f64,
    /// Rotation about the vertical, degrees clockwise.
    pub yaw_deg: f64,
    /// Mean distance to its neighbours, metres, for the sky's occlusion between trees
    /// (1/√density); negative for a tree standing alone.
    pub spacing_m: f64,
    /// The ground's unit normal under the tree: its z for the sky's occlusion by the slope,
    /// all of it for the stand's depths along the eye and the sun, sheared onto the slope.
    pub ground_normal: DVec3,
}

/// Everything needed to draw any frame of a scenario.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The scenario's name.
    pub name: String,
    /// Terrain heights, normals and chunks.
    pub terrain: Terrain,
    /// The scenario's height range (min, max), metres: relative altitude 0..1 for shading.
    pub height_range_m: (f64, f64),
    /// The sun over simulation time.
    pub sun: SunPath,
    /// The camera over simulation time.
    pub camera: CameraPath,
    /// Fixed timestep, seconds.
    pub dt_s: f64,
    /// Frames in the flythrough.
    pub frame_count: u64,
    /// Image size and view settings.
    pub render: RenderDesc,
    /// Tree species.
    pub species: Vec<Species>,
    /// Trees placed one by one.
    pub trees: Vec<Tree>,
    /// Species scattered over the terrain (see `forest::scatter`).
    pub forest: Vec<ScatterLayer>,
    /// How light fields are baked.
    pub bake: BakeSettings,
}

impl Scene {
    /// Loads what `scenario` references and prepares its paths.
    pub fn build(scenario: &Scenario) -> Result<Self, SceneError> {
        let terrain = Terrain::load(&scenario.terrain)?;
        let species = (0..scenario.species.len()).map(|k| build_species(scenario, k)).collect::<Result<Vec<_>, _>>()?;
        Ok(Scene {
            trees: build_trees(scenario, &terrain),
            forest: build_forest(scenario)?,
            species,
            bake: bake_settings(scenario),
            name: scenario.name.clone(),
            terrain,
            height_range_m: scenario.terrain.height_range_m,
            sun: SunPath::from_desc(&scenario.sun, GeoFrame::of_terrain(&scenario.terrain)),
            camera: CameraPath::from_desc(&scenario.flythrough),
            dt_s: scenario.flythrough.dt_s,
            frame_count: scenario.flythrough.frame_count(),
            render: scenario.render.clone(),
        })
    }

    /// Brings the scene to `scenario`, rebuilding only the parts `changes` names (see
    /// `reload::Changes`). Every new part is built before any is replaced, so on an error the
    /// scene is left exactly as it was.
    pub fn apply(&mut self, scenario: &Scenario, changes: &Changes) -> Result<(), SceneError> {
        let terrain = changes.terrain.then(|| Terrain::load(&scenario.terrain)).transpose()?;
        let species: Vec<(usize, Species)> = if changes.species_list {
            (0..scenario.species.len()).map(|k| Ok((k, build_species(scenario, k)?))).collect::<Result<_, SceneError>>()?
        } else {
            changes.species.iter().map(|&k| Ok((k, build_species(scenario, k)?))).collect::<Result<_, SceneError>>()?
        };
        let forest = changes.scatter.then(|| build_forest(scenario)).transpose()?;
        if let Some(t) = terrain {
            self.terrain = t;
            self.height_range_m = scenario.terrain.height_range_m;
        }
        if changes.species_list {
            self.species = species.into_iter().map(|(_, s)| s).collect();
        } else {
            for (k, s) in species {
                self.species[k] = s;
            }
        }
        if let Some(f) = forest {
            self.forest = f;
        }
        if changes.placed_trees {
            self.trees = build_trees(scenario, &self.terrain);
        }
        // A sun that follows the camera reads the terrain's place on the Earth.
        if changes.sun || changes.terrain {
            self.sun = SunPath::from_desc(&scenario.sun, GeoFrame::of_terrain(&scenario.terrain));
        }
        if changes.camera {
            self.camera = CameraPath::from_desc(&scenario.flythrough);
            self.dt_s = scenario.flythrough.dt_s;
            self.frame_count = scenario.flythrough.frame_count();
        }
        self.bake = bake_settings(scenario);
        self.render = scenario.render.clone();
        self.name = scenario.name.clone();
        Ok(())
    }

    /// Whether the scene's frames draw any tree: trees placed one by one, or a forest drawn
    /// within a positive distance.
    pub fn draws_trees(&self) -> bool {
        !self.trees.is_empty() || self.streams_forest()
    }

    /// The tallest tree the scene may draw, metres: of its placed trees and its scattered
    /// layers (their height grown by the whole variation); 0 without trees.
    pub fn tallest_tree_m(&self) -> f64 {
        let placed = self.trees.iter().map(|t| t.height);
        let scattered = self.forest.iter().map(|l| l.height_m * (1.0 + l.height_variation.max(0.0)));
        placed.chain(scattered).fold(0.0, f64::max)
    }

    /// Per species, whether a placed tree or a forest layer uses it.
    pub fn species_in_use(&self) -> Vec<bool> {
        (0..self.species.len()).map(|k| self.trees.iter().any(|t| t.species == k) || self.forest.iter().any(|l| l.species == k)).collect()
    }

    /// Whether the scattered forest is drawn (it has layers and a positive distance).
    pub fn streams_forest(&self) -> bool {
        !self.forest.is_empty() && self.render.forest_distance_m > 0.0
    }

    /// Simulation time of frame `k`: k·dt, computed from k so that no error accumulates.
    pub fn sim_time(&self, k: u64) -> f64 {
        k as f64 * self.dt_s
    }

    /// The input of frame `k` of the flythrough.
    pub fn frame_input(&self, k: u64) -> FrameInput {
        let t = self.sim_time(k);
        let camera = self.camera.at(t);
        FrameInput { camera, fov_y_deg: self.render.fov_y_deg, sim_time_s: t, sun: self.sun.at(t, camera.position) }
    }
}

/// How the scenario's light fields are baked.
fn bake_settings(scenario: &Scenario) -> BakeSettings {
    let lf = &scenario.lightfield;
    BakeSettings { layout: ViewLayout { n: lf.views_n }, resolution: lf.view_resolution, depth_bits: lf.depth_bits }
}

/// Species `k` of `scenario`, its model built or loaded.
fn build_species(scenario: &Scenario, k: usize) -> Result<Species, SceneError> {
    let s = &scenario.species[k];
    let model = forest::build_model(s).map_err(|source| SceneError::Model { index: k, source })?;
    let companion_files = match &s.model {
        crate::scenario::ModelDesc::Mesh { path, .. } => forest::obj::companion_files(path),
        crate::scenario::ModelDesc::Procedural(_) => Vec::new(),
    };
    Ok(Species { name: s.name.clone(), model, companion_files })
}

/// The trees the scenario places one by one, standing on `terrain`.
fn build_trees(scenario: &Scenario, terrain: &Terrain) -> Vec<Tree> {
    let (on_land, in_water): (Vec<_>, Vec<_>) = scenario.trees.iter().enumerate().partition(|(_, t)| !terrain.heightmap.water_at(DVec2::from(t.position)));
    for (k, t) in &in_water {
        tracing::warn!("trees[{k}] ({}) stands in water at ({:.1}, {:.1}): not drawn", t.species, t.position.0, t.position.1);
    }
    on_land
        .into_iter()
        .map(|(_, t)| {
            let species = scenario.species.iter().position(|s| s.name == t.species).expect("validated");
            let xy = DVec2::from(t.position);
            Tree {
                species,
                base: xy.extend(terrain.heightmap.height_at(xy)),
                height: t.height_m.unwrap_or(scenario.species[species].height_m),
                yaw_deg: t.yaw_deg,
                spacing_m: -1.0,
                ground_normal: terrain.heightmap.normal_at(xy),
            }
        })
        .collect()
}

/// The scenario's forest layers, their density masks loaded.
fn build_forest(scenario: &Scenario) -> Result<Vec<ScatterLayer>, SceneError> {
    scenario
        .forest
        .iter()
        .enumerate()
        .map(|(index, l)| {
            let mask = l.mask.as_deref().map(DensityMask::load).transpose().map_err(|message| SceneError::Mask { index, message })?;
            let species = scenario.species.iter().position(|s| s.name == l.species).expect("validated");
            Ok(ScatterLayer {
                species,
                density_per_m2: l.density_per_ha / 10_000.0,
                slope_deg: l.slope_deg,
                altitude_m: l.altitude_m,
                mask,
                height_m: scenario.species[species].height_m,
                height_variation: l.height_variation,
                seed: l.seed,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    // The shadow maps reach up to the tallest tree (`casting_up_to`): a bound that a scattered
    // tree exceeded would cut its shadow's top off, and a loose one would waste depth range.
    #[test]
    fn the_tallest_tree_bounds_every_scattered_tree_and_is_reached() {
        let scenario = crate::scenario::load_file(std::path::Path::new("scenarios/demo.ron")).expect("the demo loads");
        let scene = Scene::build(&scenario).expect("the demo builds");
        let bound = scene.tallest_tree_m();
        let mut tallest: f64 = 0.0;
        for (k, layer) in scene.forest.iter().enumerate() {
            for tile in (0..12).flat_map(|x| (0..12).map(move |y| (x, y))) {
                for t in crate::forest::scatter::tile_trees(layer, k, &scene.terrain.heightmap, tile) {
                    assert!(t.height <= bound, "a tree of {} m against a bound of {bound} m", t.height);
                    tallest = tallest.max(t.height);
                }
            }
        }
        // The spruce: 22 m grown by its whole variation of 0.2.
        assert!((bound - 22.0 * 1.2).abs() < 1e-9, "{bound}");
        assert!(tallest > 0.99 * bound, "the tallest of the tiles scattered is {tallest} m of {bound}");
    }
}
