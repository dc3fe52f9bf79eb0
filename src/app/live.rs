//! A scene kept live: loaded from its scenario file, then brought up to date whenever the
//! file or a file it references changes, rebuilding only what changed. A scenario that fails
//! to load or build never replaces the last good one.

use super::bake::{check_view_count, check_views, TooManyViews};
use crate::gpu::GpuContext;
use crate::lightfield::{cook, LightFieldBake, ViewLayout};
use crate::reload::{referenced_files, Changes};
use crate::render::Renderer;
use crate::scenario::{self, Scenario, ScenarioError};
use crate::scene::{Scene, SceneError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a scenario could not be (re)loaded. The message names the file, line, column and field.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The scenario file is unreadable or invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A referenced file could not be loaded.
    #[error("{path}: {source}", path = .path.display())]
    Scene {
        /// The scenario file.
        path: PathBuf,
        /// What went wrong.
        #[source]
        source: SceneError,
    },
    /// The light fields need more texture layers than the adapter has.
    #[error(transparent)]
    Views(#[from] TooManyViews),
}

impl LoadError {
    /// The whole message, with the causes.
    pub fn describe(&self) -> String {
        let mut text = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            text = format!("{text}: {c}");
            cause = c.source();
        }
        text
    }
}

/// What a reload did.
#[derive(Debug, Clone, PartialEq)]
pub struct Reloaded {
    /// What was rebuilt, in words (see [`Changes::rebuilt`]); empty when nothing changed.
    pub rebuilt: Vec<String>,
    /// Time to load, rebuild and upload, milliseconds.
    pub ms: f64,
}

/// A scenario file and the scene built from its last good version.
pub struct LiveScene {
    /// The scenario file.
    pub path: PathBuf,
    /// Its last good version.
    pub scenario: Scenario,
    /// The scene built from it.
    pub scene: Scene,
    /// One light field per species, in order (empty when the scene draws no trees).
    pub lightfields: Vec<LightFieldBake>,
    cache_dir: Option<PathBuf>,
}

impl LiveScene {
    /// Loads the scenario at `path`, builds its scene and cooks its light fields (through the
    /// cache in `cache_dir`).
    pub fn load(ctx: &GpuContext, path: &Path, cache_dir: Option<PathBuf>) -> Result<Self, LoadError> {
        let scenario = scenario::load_file(path)?;
        let scene = Scene::build(&scenario).map_err(|source| LoadError::Scene { path: path.to_owned(), source })?;
        let mut live = LiveScene { path: path.to_owned(), scenario, scene, lightfields: Vec::new(), cache_dir };
        if live.scene.draws_trees() {
            check_views(ctx, &live.scene)?;
            live.lightfields = (0..live.scene.species.len()).map(|k| live.cook(ctx, k)).collect();
        }
        Ok(live)
    }

    fn cook(&self, ctx: &GpuContext, k: usize) -> LightFieldBake {
        let s = &self.scene.species[k];
        let (bake, report) = cook(&ctx.device, &ctx.queue, &s.name, &s.model, self.scene.bake, self.cache_dir.as_deref());
        let how = if report.from_cache { "loaded from the cache" } else { "baked" };
        tracing::info!("light field {}: {how} in {:.2} s", s.name, report.seconds);
        bake
    }

    /// The files the scene is built from: the scenario, what it references, and the meshes'
    /// materials and textures.
    pub fn files(&self) -> Vec<PathBuf> {
        let mut files = referenced_files(&self.path, &self.scenario);
        files.extend(self.scene.species.iter().flat_map(|s| s.companion_files.iter().cloned()));
        files
    }

    /// `touched` with the mesh of every species one of whose companion files was touched: a
    /// material or texture edit is an edit of its mesh.
    fn as_referenced(&self, touched: &[PathBuf]) -> Vec<PathBuf> {
        let mut out = touched.to_vec();
        for (k, species) in self.scene.species.iter().enumerate() {
            let hit = species.companion_files.iter().any(|c| touched.iter().any(|t| crate::reload::same_file(t, c)));
            if let Some(mesh) = crate::reload::mesh_path(&self.scenario, k).filter(|_| hit) {
                out.push(mesh.to_owned());
            }
        }
        out
    }

    /// Loads the scenario file again and applies what changed to the scene and `renderer`;
    /// `touched` are the files the watcher saw change. On an error nothing changes.
    pub fn reload(&mut self, ctx: &GpuContext, renderer: &mut Renderer, touched: &[PathBuf]) -> Result<Reloaded, LoadError> {
        let start = Instant::now();
        let new = scenario::load_file(&self.path)?;
        let changes = Changes::between(&self.scenario, &new, &self.as_referenced(touched));
        let rebuilt = changes.rebuilt(&new);
        if changes.is_empty() {
            // Only comments, layout or the name changed.
            self.scene.name = new.name.clone();
            self.scenario = new;
            return Ok(Reloaded { rebuilt, ms: ms(start) });
        }
        // Checked first: `Scene::apply` either succeeds or leaves the scene as it was.
        if !new.species.is_empty() {
            check_view_count(ctx, ViewLayout { n: new.lightfield.views_n })?;
        }
        self.scene.apply(&new, &changes).map_err(|source| LoadError::Scene { path: self.path.clone(), source })?;
        if !self.scene.draws_trees() {
            // Cooked again, all of them, when trees are drawn again.
            self.lightfields.clear();
        } else {
            let count = self.scene.species.len();
            if changes.species_list || self.lightfields.len() != count {
                self.lightfields = (0..count).map(|k| self.cook(ctx, k)).collect();
            } else {
                for &k in &changes.species {
                    self.lightfields[k] = self.cook(ctx, k);
                }
            }
        }
        renderer.apply(&ctx.device, &ctx.queue, &self.scene, &changes, &self.lightfields);
        self.scenario = new;
        Ok(Reloaded { rebuilt, ms: ms(start) })
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}
