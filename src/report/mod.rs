//! `sylva report error-vs-time`: every reconstruction mode and parameter setting rendered at
//! held-out view directions and measured against the mesh under the same shading, with GPU
//! time: the paper's Table 1 with a number for error.

pub mod bench;
pub mod frames;
pub mod color;
pub mod handover;
pub mod metrics;
pub mod plot;
pub mod profile;
pub mod screen_size;

use crate::gpu::GpuContext;
use crate::lightfield::{cook, BakeSettings, ViewLayout};
use crate::scenario::{ImpostorParams, TreeMode};
use crate::scene::Scene;
use bench::{bench_scene, view_from, Bench, TREE_HEIGHT_M};
use glam::DVec3;
use metrics::Metrics;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::Path;

/// How much to measure.
#[derive(Debug, Clone, Copy)]
pub struct ReportOptions {
    /// Image side, pixels.
    pub size: u32,
    /// Renders per setting and direction; the median GPU time is kept.
    pub repeats: u32,
    /// Fewer directions and settings (for CI).
    pub quick: bool,
}

/// Where to save the renders of each mode's default setting (and the geometry references),
/// one PNG per species, mode and direction; `None` saves nothing.
pub type ImageDir<'a> = Option<&'a Path>;

/// One measured view direction.
#[derive(Debug, Clone, Serialize)]
pub struct Direction {
    /// Why it was chosen: "midpoint" (centre of a lattice triangle), "random", "low", "high".
    pub kind: &'static str,
    /// Degrees clockwise from north.
    pub azimuth_deg: f64,
    /// Degrees above the horizon.
    pub elevation_deg: f64,
}

/// The parameters of a setting.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Params {
    /// Most iterations.
    pub max_iterations: u32,
    /// Ray-casting steps across the sphere.
    pub ray_steps: u32,
    /// Hybrid threshold (bounding radii).
    pub hybrid_threshold: f64,
    /// Lattice N.
    pub views_n: u32,
    /// Views, 2N(N+1)+1.
    pub views: u32,
    /// Texels per view side.
    pub view_resolution: u32,
    /// Depth bits.
    pub depth_bits: u32,
}

/// One row of the report: a mode and setting, averaged over the directions.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Species.
    pub species: String,
    /// Mode name.
    pub mode: &'static str,
    /// Its parameters.
    pub params: Params,
    /// True on each mode's default setting.
    pub default: bool,
    /// Median GPU ms of the forest pass, mean over directions.
    pub ms: f64,
    /// Mean colour RMSE, 8-bit levels.
    pub rmse: f64,
    /// PSNR of the mean RMSE, dB.
    pub psnr: f64,
    /// Mean silhouette IoU.
    pub iou: f64,
    /// Mean depth error, bounding radii.
    pub depth_err: f64,
    /// On the Pareto front of error against time (no faster setting has lower error).
    pub pareto: bool,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Adapter it was measured on.
    pub adapter: crate::budget::AdapterReport,
    /// Scenario name.
    pub scenario: String,
    /// Image side.
    pub size: u32,
    /// Directions measured, the same for every row.
    pub directions: Vec<Direction>,
    /// Rows, species by species.
    pub rows: Vec<Row>,
    /// Each mode's default setting by the tree's size on screen (`screen_size`).
    pub by_screen_size: Vec<screen_size::SizeRow>,
}

fn setting(mode: TreeMode, params: ImpostorParams, bake: BakeSettings, default: bool) -> (TreeMode, ImpostorParams, BakeSettings, bool) {
    (mode, params, bake, default)
}

/// Every setting measured: each mode's default, then sweeps of one parameter at a time.
/// `max_layers`: the adapter's texture array limit; view counts above it are not measured.
fn settings(base: BakeSettings, quick: bool, max_layers: u32) -> Vec<(TreeMode, ImpostorParams, BakeSettings, bool)> {
    // Each mode measured alone, at whatever size the bench draws it.
    let p = ImpostorParams { far_below_px: 0.0, mid_below_px: 0.0, ..ImpostorParams::default() };
    let mut out = vec![
        setting(TreeMode::Geometry, p, base, true),
        setting(TreeMode::Billboard, p, base, true),
        setting(TreeMode::Iterative, p, base, true),
        setting(TreeMode::Raycast, p, base, true),
        setting(TreeMode::Hybrid, p, base, true),
    ];
    if quick {
        return out;
    }
    for it in [1, 2, 3] {
        out.push(setting(TreeMode::Iterative, ImpostorParams { max_iterations: it, ..p }, base, false));
    }
    for steps in [8, 16, 64] {
        out.push(setting(TreeMode::Raycast, ImpostorParams { ray_steps: steps, ..p }, base, false));
        out.push(setting(TreeMode::Hybrid, ImpostorParams { ray_steps: steps, ..p }, base, false));
    }
    for threshold in [0.02, 0.1, 0.2] {
        out.push(setting(TreeMode::Hybrid, ImpostorParams { hybrid_threshold: threshold, ..p }, base, false));
    }
    let variants = [
        BakeSettings { layout: ViewLayout { n: 4 }, ..base },
        BakeSettings { layout: ViewLayout { n: 6 }, ..base },
        BakeSettings { layout: ViewLayout { n: 12 }, ..base },
        BakeSettings { resolution: (base.resolution / 2).max(16), ..base },
        BakeSettings { resolution: (base.resolution * 2).min(512), ..base },
        BakeSettings { depth_bits: if base.depth_bits == 16 { 8 } else { 16 }, ..base },
    ];
    for bake in variants.into_iter().filter(|v| *v != base && v.layout.count() <= max_layers) {
        for mode in [TreeMode::Iterative, TreeMode::Raycast, TreeMode::Hybrid] {
            out.push(setting(mode, p, bake, false));
        }
    }
    out
}

/// The held-out directions: lattice triangle centroids (where error peaks) spread over
/// elevation, seeded random directions, and a low and a high one.
pub fn directions(quick: bool) -> Vec<(Direction, DVec3)> {
    let mut mids = ViewLayout::PAPER.triangle_midpoints();
    mids.sort_by(|a, b| a.z.total_cmp(&b.z).then(a.x.total_cmp(&b.x)));
    let picks = if quick { 1 } else { 6 };
    let mut out: Vec<(&'static str, DVec3)> = (0..picks).map(|k| ("midpoint", mids[(2 * k + 1) * mids.len() / (2 * picks)])).collect();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(181);
    let random = if quick { 1 } else { 3 };
    for _ in 0..random {
        let (az, el): (f64, f64) = (rng.random_range(0.0..360.0), rng.random_range(10.0..80.0));
        out.push(("random", dir(az, el)));
    }
    out.push(("low", dir(rng.random_range(0.0..360.0), 3.0)));
    if !quick {
        out.push(("high", dir(rng.random_range(0.0..360.0), 87.0)));
    }
    out.into_iter()
        .map(|(kind, d)| {
            let azimuth_deg = d.x.atan2(d.y).to_degrees().rem_euclid(360.0);
            (Direction { kind, azimuth_deg, elevation_deg: d.z.asin().to_degrees() }, d)
        })
        .collect()
}

fn dir(azimuth_deg: f64, elevation_deg: f64) -> DVec3 {
    crate::sun::SunPosition { azimuth_deg, elevation_deg }.direction()
}

/// Measures every setting for every species of `scene`. Light fields go through `cache_dir`.
pub fn error_vs_time(ctx: &GpuContext, scene: &Scene, options: ReportOptions, cache_dir: Option<&Path>, images: ImageDir<'_>) -> Report {
    let dirs = directions(options.quick);
    let mut bench = Bench::new(ctx, options.size);
    let mut rows = Vec::new();
    let mut by_screen_size = Vec::new();
    for species in &scene.species {
        let radius_m = f64::from(species.model.bounds().radius) * TREE_HEIGHT_M;
        let all = settings(scene.bake, options.quick, ctx.device.limits().max_texture_array_layers);
        let mut by_bake: Vec<BakeSettings> = Vec::new();
        for s in &all {
            if !by_bake.contains(&s.2) {
                by_bake.push(s.2);
            }
        }
        let mut render = scene.render.clone();
        render.trees = TreeMode::Geometry;
        let reference_scene = bench_scene(species, scene.bake, render.clone());
        // The mesh is lit with the light's path from the scenario's own bake, like every mode.
        let (reference_bake, _) = cook(&ctx.device, &ctx.queue, &species.name, &species.model, scene.bake, cache_dir);
        by_screen_size.extend(screen_size::species_rows(ctx, scene, species, &reference_bake, options));
        let mut geometry = bench.renderer(&reference_scene, std::slice::from_ref(&reference_bake));
        let references: Vec<_> = dirs.iter().map(|(_, d)| bench.capture(&mut geometry, &reference_scene, &view_from(&reference_scene, *d), options.repeats)).collect();
        let save = |mode: &str, k: usize, img: &image::RgbaImage| {
            if let Some(dir) = images {
                let file = dir.join(format!("{}_{mode}_{k}.png", species.name));
                if let Err(e) = std::fs::create_dir_all(dir).map_err(|e| e.to_string()).and_then(|_| img.save(&file).map_err(|e| e.to_string())) {
                    tracing::warn!("{}: {e}", file.display());
                }
            }
        };
        for (k, r) in references.iter().enumerate() {
            save("geometry", k, &r.image);
        }
        for bake_settings in by_bake {
            let (bake, _) = cook(&ctx.device, &ctx.queue, &species.name, &species.model, bake_settings, cache_dir);
            let bscene = bench_scene(species, bake_settings, render.clone());
            let mut renderer = bench.renderer(&bscene, std::slice::from_ref(&bake));
            for (mode, params, _, default) in all.iter().filter(|s| s.2 == bake_settings) {
                let settings = crate::scenario::RenderDesc { trees: *mode, impostor: *params, ..render.clone() };
                renderer.set_settings(&ctx.device, settings);
                let mut measured: Vec<Metrics> = Vec::new();
                let mut ms = 0.0;
                for (k, ((_, d), reference)) in dirs.iter().zip(&references).enumerate() {
                    let c = bench.capture(&mut renderer, &bscene, &view_from(&bscene, *d), options.repeats);
                    if *default && bake_settings == scene.bake {
                        save(mode.name(), k, &c.image);
                    }
                    measured.push(metrics::compare(reference, &c, radius_m));
                    ms += c.ms;
                }
                let m = metrics::mean(&measured);
                let l = bake_settings.layout;
                rows.push(Row {
                    species: species.name.clone(),
                    mode: mode.name(),
                    params: Params {
                        max_iterations: params.max_iterations,
                        ray_steps: params.ray_steps,
                        hybrid_threshold: params.hybrid_threshold,
                        views_n: l.n,
                        views: l.count(),
                        view_resolution: bake_settings.resolution,
                        depth_bits: bake_settings.depth_bits,
                    },
                    default: *default,
                    ms: ms / dirs.len() as f64,
                    rmse: m.rmse,
                    psnr: m.psnr,
                    iou: m.iou,
                    depth_err: m.depth_err,
                    pareto: false,
                });
                tracing::info!("{} {}: {:.3} ms, RMSE {:.2}", species.name, mode.name(), rows.last().unwrap().ms, m.rmse);
            }
        }
    }
    mark_pareto(&mut rows);
    Report { adapter: ctx.info.clone(), scenario: scene.name.clone(), size: options.size, directions: dirs.into_iter().map(|d| d.0).collect(), rows, by_screen_size }
}

/// Marks, per species, the impostor rows no faster row beats on error.
fn mark_pareto(rows: &mut [Row]) {
    let species: Vec<String> = rows.iter().map(|r| r.species.clone()).collect();
    for s in species {
        let mut idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].species == s && rows[i].mode != "geometry").collect();
        idx.sort_by(|&a, &b| rows[a].ms.total_cmp(&rows[b].ms));
        let mut best = f64::INFINITY;
        for i in idx {
            if rows[i].rmse < best {
                best = rows[i].rmse;
                rows[i].pareto = true;
            }
        }
    }
}

impl Report {
    /// The default row of `mode` for `species`.
    pub fn default_row(&self, species: &str, mode: TreeMode) -> Option<&Row> {
        self.rows.iter().find(|r| r.species == species && r.mode == mode.name() && r.default)
    }

    /// The markdown tables, one per species, with the hybrid/raycast ratios.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "Measured on {} ({}), {}×{} px, {} held-out directions; error against the mesh under the same shading.\n",
            self.adapter.name, self.adapter.backend, self.size, self.size, self.directions.len()
        );
        let mut species: Vec<&str> = self.rows.iter().map(|r| r.species.as_str()).collect();
        species.dedup();
        for s in species {
            out += &format!("\n### {s}\n\n| mode | iterations | ray steps | threshold | views | view px | depth bits | GPU ms | RMSE | PSNR dB | IoU | depth err | Pareto |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
            for r in self.rows.iter().filter(|r| r.species == s) {
                let p = &r.params;
                out += &format!(
                    "| {}{} | {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | {:.1} | {:.3} | {:.4} | {} |\n",
                    r.mode,
                    if r.default { " (default)" } else { "" },
                    p.max_iterations,
                    p.ray_steps,
                    p.hybrid_threshold,
                    p.views,
                    p.view_resolution,
                    p.depth_bits,
                    r.ms,
                    r.rmse,
                    r.psnr,
                    r.iou,
                    r.depth_err,
                    if r.pareto { "●" } else { "" }
                );
            }
            if let (Some(h), Some(rc), Some(it), Some(g)) = (
                self.default_row(s, TreeMode::Hybrid),
                self.default_row(s, TreeMode::Raycast),
                self.default_row(s, TreeMode::Iterative),
                self.default_row(s, TreeMode::Geometry),
            ) {
                out += &format!(
                    "\nhybrid / raycast: time {:.2}×, RMSE {:.2}×; iterative / raycast: time {:.2}×, RMSE {:.2}×; geometry / hybrid time {:.2}×\n",
                    h.ms / rc.ms,
                    h.rmse / rc.rmse,
                    it.ms / rc.ms,
                    it.rmse / rc.rmse,
                    g.ms / h.ms
                );
            }
        }
        if !self.by_screen_size.is_empty() {
            out += &format!("\n### By size on screen\n\n{}", screen_size::markdown(&self.by_screen_size));
        }
        out
    }
}
