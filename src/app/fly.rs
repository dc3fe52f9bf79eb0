//! The headless flythrough host: renders frame k at simulation time k·dt, writes PNG frames and
//! measures every frame against the budget.

use super::headless::{HeadlessTarget, COLOR_FORMAT};
use crate::budget::{BudgetReport, FrameRecord, GpuTimer, Summary};
use crate::gpu::GpuContext;
use crate::lightfield::LightFieldBake;
use crate::scenario::TreeMode;
use crate::render::Renderer;
use crate::scene::Scene;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run a flythrough.
#[derive(Debug, Clone)]
pub struct FlyOptions {
    /// Folder for `frame_NNNNN.png` and `budget.json` (created if missing).
    pub out_dir: PathBuf,
    /// Render only the first N frames.
    pub frames: Option<u64>,
    /// Image size, overriding the scenario's.
    pub size: Option<(u32, u32)>,
    /// Write PNG frames (budget.json is always written).
    pub write_png: bool,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
    /// How trees are drawn, overriding the scenario's.
    pub trees: Option<TreeMode>,
}

/// Why a flythrough stopped.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    /// An output file or folder could not be written.
    #[error("{path}: {source}", path = .path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A frame could not be encoded as PNG.
    #[error("{path}: cannot encode the frame: {message}", path = .path.display())]
    Png {
        /// The frame file.
        path: PathBuf,
        /// What the encoder said.
        message: String,
    },
}

fn write_err(path: &Path) -> impl FnOnce(std::io::Error) -> FlyError + '_ {
    move |source| FlyError::Write { path: path.to_owned(), source }
}

/// Writes an RGBA frame as PNG with fast compression (frames are many; size matters less).
pub fn write_png(path: &Path, img: &image::RgbaImage) -> Result<(), FlyError> {
    use image::ImageEncoder;
    let file = std::fs::File::create(path).map_err(write_err(path))?;
    let encoder = image::codecs::png::PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    encoder
        .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgba8)
        .map_err(|e| FlyError::Png { path: path.to_owned(), message: e.to_string() })
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Renders `scene`'s flythrough and writes `budget.json`; returns the report.
/// `lightfields` holds one light field per species (empty when trees are drawn as geometry).
pub fn fly(ctx: &GpuContext, scene: &Scene, lightfields: &[LightFieldBake], opts: &FlyOptions) -> Result<BudgetReport, FlyError> {
    std::fs::create_dir_all(&opts.out_dir).map_err(write_err(&opts.out_dir))?;
    let size = opts.size.unwrap_or(scene.render.size);
    let frame_count = opts.frames.map_or(scene.frame_count, |n| n.min(scene.frame_count));
    let budget_ms = scene.render.budget_ms;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut renderer = Renderer::new(device, queue, scene, lightfields, COLOR_FORMAT);
    let trees_mode = opts.trees.unwrap_or(scene.render.trees);
    renderer.set_tree_mode(device, trees_mode);
    let target = HeadlessTarget::new(device, size);
    let mut timer = GpuTimer::new(device, queue);
    if timer.is_none() {
        tracing::warn!("the adapter has no timestamp queries: GPU times are reported as 0");
    }
    let bar = if opts.progress && frame_count > 30 {
        indicatif::ProgressBar::new(frame_count)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut frames = Vec::with_capacity(frame_count as usize);
    for k in 0..frame_count {
        let start = Instant::now();
        let input = scene.frame_input(k);
        let mut encoder = device.create_command_encoder(&Default::default());
        if let Some(t) = timer.as_mut() {
            t.begin_frame();
        }
        let stats = renderer.render(queue, &mut encoder, scene, &input, &target.targets(), timer.as_mut());
        if let Some(t) = timer.as_ref() {
            t.resolve(&mut encoder);
        }
        target.copy_to_readback(&mut encoder);
        queue.submit([encoder.finish()]);
        let cpu_ms = ms(start);
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
        let wall_ms = ms(start);
        let passes: BTreeMap<String, f64> = timer
            .as_ref()
            .map(|t| t.read(device, queue))
            .unwrap_or_default()
            .into_iter()
            .map(|(name, v)| (name.to_owned(), v))
            .collect();
        let record = FrameRecord {
            index: k,
            sim_time_s: input.sim_time_s,
            cpu_ms,
            gpu_ms: passes.values().sum(),
            wall_ms,
            passes_ms: passes,
            trees_drawn: stats.trees_drawn,
            terrain_triangles: stats.terrain.triangles,
            over_budget: wall_ms > budget_ms,
        };
        if record.over_budget {
            let (part, part_ms) = record.costliest();
            bar.suspend(|| {
                tracing::warn!(
                    "frame {k} over budget: {wall_ms:.2} ms > {budget_ms:.2} ms (costliest: {part} {part_ms:.2} ms)"
                )
            });
        }
        frames.push(record);
        if opts.write_png {
            let path = opts.out_dir.join(format!("frame_{k:05}.png"));
            write_png(&path, &target.read_image(device))?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let report = BudgetReport {
        adapter: ctx.info.clone(),
        scenario: scene.name.clone(),
        size: [size.0, size.1],
        trees_mode: if scene.draws_trees() { trees_mode.name().into() } else { "none".into() },
        dt_s: scene.dt_s,
        budget_ms,
        summary: Summary::of(&frames),
        frames,
    };
    let path = opts.out_dir.join("budget.json");
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&path, json).map_err(write_err(&path))?;
    Ok(report)
}
