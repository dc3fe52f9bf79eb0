//! A scene: a validated scenario turned into what the renderer draws from (loaded terrain,
//! sun and camera paths). Data flows one way: scenario → scene → frame.

use crate::camera::CameraPath;
use crate::render::FrameInput;
use crate::scenario::{RenderDesc, Scenario};
use crate::sun::SunPath;
use crate::terrain::{HeightmapError, Terrain};

/// Why a scene could not be built from a valid scenario (a referenced file is bad).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The terrain's heightmap could not be loaded.
    #[error("field `terrain.heightmap`")]
    Heightmap(#[from] HeightmapError),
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
}

impl Scene {
    /// Loads what `scenario` references and prepares its paths.
    pub fn build(scenario: &Scenario) -> Result<Self, SceneError> {
        let terrain = Terrain::load(&scenario.terrain)?;
        Ok(Scene {
            name: scenario.name.clone(),
            terrain,
            height_range_m: scenario.terrain.height_range_m,
            sun: SunPath::from_desc(&scenario.sun),
            camera: CameraPath::from_desc(&scenario.flythrough),
            dt_s: scenario.flythrough.dt_s,
            frame_count: scenario.flythrough.frame_count(),
            render: scenario.render.clone(),
        })
    }

    /// Simulation time of frame `k`: k·dt, computed from k so that no error accumulates.
    pub fn sim_time(&self, k: u64) -> f64 {
        k as f64 * self.dt_s
    }

    /// The input of frame `k` of the flythrough.
    pub fn frame_input(&self, k: u64) -> FrameInput {
        let t = self.sim_time(k);
        FrameInput {
            camera: self.camera.at(t),
            fov_y_deg: self.render.fov_y_deg,
            sim_time_s: t,
            sun: self.sun.at(t),
        }
    }
}
