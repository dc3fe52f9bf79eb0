//! Cooking the light fields a scene needs, through the on-disk cache, with a line per species.

use crate::gpu::GpuContext;
use crate::lightfield::{cook, CookReport, LightFieldBake, ViewLayout};
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// Environment variable naming the light field cache folder.
pub const CACHE_ENV: &str = "SYLVA_CACHE";

/// The cache folder: `SYLVA_CACHE`, else `cache/lightfields` under the current folder.
pub fn default_cache_dir() -> PathBuf {
    std::env::var_os(CACHE_ENV).map_or_else(|| PathBuf::from("cache/lightfields"), PathBuf::from)
}

/// One species' cooked light field and how it was obtained.
pub struct Cooked {
    /// Species name.
    pub species: String,
    /// The light field.
    pub bake: LightFieldBake,
    /// Time, memory, cache hit.
    pub report: CookReport,
}

impl Cooked {
    /// The line `sylva bake` prints.
    pub fn describe(&self) -> String {
        let s = &self.bake.settings;
        let how = if self.report.from_cache { "loaded from the cache" } else { "baked" };
        format!(
            "{}: {} views at {r}×{r}, {}-bit depth, {how} in {:.2} s, {:.1} MiB of textures with mipmaps",
            self.species,
            s.layout.count(),
            s.depth_bits,
            self.report.seconds,
            self.report.texture_bytes as f64 / (1 << 20) as f64,
            r = s.resolution,
        )
    }
}

/// The scenario asks for more views than the adapter's texture arrays can hold.
#[derive(Debug, thiserror::Error)]
#[error("field `lightfield.views_n`: {views} views need {views} texture layers, and the adapter {adapter} allows {limit}: lower views_n")]
pub struct TooManyViews {
    /// Views asked for.
    pub views: u32,
    /// The adapter's limit.
    pub limit: u32,
    /// The adapter.
    pub adapter: String,
}

/// Checks that the adapter's texture arrays hold a layer per view of the scene's bakes.
pub fn check_views(ctx: &GpuContext, scene: &Scene) -> Result<(), TooManyViews> {
    check_view_count(ctx, scene.bake.layout)
}

/// Checks that the adapter's texture arrays hold a layer per view of `layout`.
pub fn check_view_count(ctx: &GpuContext, layout: ViewLayout) -> Result<(), TooManyViews> {
    let (views, limit) = (layout.count(), ctx.device.limits().max_texture_array_layers);
    if views > limit {
        return Err(TooManyViews { views, limit, adapter: ctx.info.name.clone() });
    }
    Ok(())
}

/// Cooks every species of `scene` that a placed tree or a forest layer uses, in species
/// order; a species that none uses gets none (`None` at its index).
pub fn cook_scene(ctx: &GpuContext, scene: &Scene, cache_dir: Option<&Path>) -> Result<Vec<Option<Cooked>>, TooManyViews> {
    check_views(ctx, scene)?;
    let in_use = scene.species_in_use();
    Ok(scene
        .species
        .iter()
        .zip(in_use)
        .map(|(s, used)| {
            if !used {
                tracing::info!("light field {}: no tree uses the species, none baked", s.name);
                return None;
            }
            let (bake, report) = cook(&ctx.device, &ctx.queue, &s.name, &s.model, scene.bake, cache_dir);
            let cooked = Cooked { species: s.name.clone(), bake, report };
            tracing::info!("light field {}", cooked.describe());
            Some(cooked)
        })
        .collect())
}
