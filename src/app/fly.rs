//! The headless flythrough host: renders frame k at simulation time k·dt, writes PNG frames and
//! measures every frame against the budget.

use super::headless::{HeadlessTarget, COLOR_FORMAT};
use crate::budget::{BudgetReport, FrameRecord, GpuTimer, PipelineCounts, Summary};
use crate::gpu::GpuContext;
use crate::lightfield::LightFieldBake;
use crate::scenario::TreeMode;
use crate::render::{FrameStats, Renderer};
use crate::scene::Scene;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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
    /// Continue the interrupted run whose `budget.json` is in `out_dir` (see [`fly`]).
    pub resume: bool,
    /// Fly the flythrough over and over: frame k shows its frame k mod its length, for
    /// `frames` frames in all (a soak of the renderer's memory and steadiness).
    pub looped: bool,
    /// Set (by a SIGINT or SIGTERM handler) to stop after the frame in flight.
    pub stop: Option<Arc<AtomicBool>>,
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
    /// `--resume` found no run it can continue in the folder.
    #[error("{path}: cannot resume: {message}", path = .path.display())]
    Resume {
        /// The folder's budget.json.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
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

/// `path` with ".part" after its name: where a file is written before it is renamed to `path`.
fn part_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(".part");
    path.with_file_name(name)
}

/// Writes an RGBA frame as PNG with fast compression (frames are many; size matters less),
/// under a temporary name renamed to `path` once whole: a process killed mid-write leaves a
/// `.part` file, never half a frame under the frame's name.
pub fn write_png(path: &Path, img: &image::RgbaImage) -> Result<(), FlyError> {
    use image::ImageEncoder;
    let part = part_path(path);
    let file = std::fs::File::create(&part).map_err(write_err(&part))?;
    let encoder = image::codecs::png::PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    encoder
        .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgba8)
        .map_err(|e| FlyError::Png { path: path.to_owned(), message: e.to_string() })?;
    std::fs::rename(&part, path).map_err(write_err(path))
}

/// Writes `text` to `path` through a temporary name, as `write_png` does.
fn write_whole(path: &Path, text: &str) -> Result<(), FlyError> {
    let part = part_path(path);
    std::fs::write(&part, text).map_err(write_err(&part))?;
    std::fs::rename(&part, path).map_err(write_err(path))
}

/// The interrupted run that `--resume` continues: `budget.json` in `dir`, of the same scenario,
/// size and tree mode.
fn interrupted_run(dir: &Path, scene: &Scene, size: (u32, u32), trees_mode: &str) -> Result<BudgetReport, FlyError> {
    let path = dir.join("budget.json");
    let fail = |message: String| FlyError::Resume { path: path.clone(), message };
    let text = std::fs::read_to_string(&path).map_err(|e| fail(e.to_string()))?;
    let run: BudgetReport = serde_json::from_str(&text).map_err(|e| fail(format!("not a budget.json: {e}")))?;
    let frames_in_order = run.frames.iter().enumerate().all(|(k, f)| f.index == k as u64);
    if !run.interrupted {
        return Err(fail("that run was not interrupted: nothing to resume".into()));
    }
    if (run.scenario.as_str(), run.size, run.trees_mode.as_str(), run.dt_s) != (scene.name.as_str(), [size.0, size.1], trees_mode, scene.dt_s) {
        return Err(fail(format!(
            "that run is of scenario {} at {}x{}, trees {}, dt {} s; this one of {} at {}x{}, trees {trees_mode}, dt {} s",
            run.scenario, run.size[0], run.size[1], run.trees_mode, run.dt_s, scene.name, size.0, size.1, scene.dt_s
        )));
    }
    if !frames_in_order {
        return Err(fail("its frames are not frames 0, 1, 2, … in order".into()));
    }
    Ok(run)
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// One frame rendered and measured.
pub struct MeasuredFrame {
    /// Its times and what it drew, as `budget.json` records them.
    pub record: FrameRecord,
    /// What each pass drew.
    pub stats: FrameStats,
    /// Each pass's pipeline statistics (empty unless asked for and offered).
    pub counts: Vec<(&'static str, PipelineCounts)>,
}

/// A scene's renderer with offscreen targets and a pass timer: renders and measures the
/// flythrough's frames one at a time. `fly` and `bench` are its hosts.
pub struct Flight<'a> {
    ctx: &'a GpuContext,
    scene: &'a Scene,
    renderer: Renderer,
    target: HeadlessTarget,
    timer: Option<GpuTimer>,
    trees_mode: TreeMode,
}

impl<'a> Flight<'a> {
    /// A renderer for `scene` at `size`, drawing trees as `trees` (the scenario's when
    /// `None`); with `statistics`, each pass also records pipeline statistics where the
    /// adapter has them.
    pub fn new(ctx: &'a GpuContext, scene: &'a Scene, lightfields: &[LightFieldBake], size: (u32, u32), trees: Option<TreeMode>, statistics: bool) -> Self {
        let (device, queue) = (&ctx.device, &ctx.queue);
        let mut renderer = Renderer::new(device, queue, scene, lightfields, COLOR_FORMAT);
        let trees_mode = trees.unwrap_or(scene.render.trees);
        renderer.set_tree_mode(device, trees_mode);
        let timer = if statistics { GpuTimer::with_statistics(device, queue) } else { GpuTimer::new(device, queue) };
        if timer.is_none() {
            tracing::warn!("the adapter has no timestamp queries: GPU times are reported as 0");
        }
        Flight { ctx, scene, renderer, target: HeadlessTarget::new(device, size), timer, trees_mode }
    }

    /// The renderer.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// How trees are drawn, as `budget.json` names it ("none" for a scene without trees).
    pub fn trees_mode_name(&self) -> &'static str {
        if self.scene.draws_trees() { self.trees_mode.name() } else { "none" }
    }

    /// Renders frame `k`, waits for it, and measures it against `budget_ms`. The colour is
    /// copied for [`Flight::image`].
    pub fn frame(&mut self, k: u64) -> MeasuredFrame {
        self.frame_showing(k, k)
    }

    /// Renders frame `k` of a run as the flythrough's frame `shown` (a looped flight shows its
    /// frames again), as [`Flight::frame`] does.
    pub fn frame_showing(&mut self, k: u64, shown: u64) -> MeasuredFrame {
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        let start = Instant::now();
        let input = self.scene.frame_input(shown);
        let mut encoder = device.create_command_encoder(&Default::default());
        if let Some(t) = self.timer.as_mut() {
            t.begin_frame();
        }
        let stats = self.renderer.render(queue, &mut encoder, self.scene, &input, &self.target.targets(), self.timer.as_mut());
        if let Some(t) = self.timer.as_ref() {
            t.resolve(&mut encoder);
        }
        self.target.copy_to_readback(&mut encoder);
        queue.submit([encoder.finish()]);
        let cpu_ms = ms(start);
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
        let wall_ms = ms(start);
        let passes: BTreeMap<String, f64> =
            self.timer.as_ref().map(|t| t.read(device, queue)).unwrap_or_default().into_iter().map(|(name, v)| (name.to_owned(), v)).collect();
        let counts = self.timer.as_ref().map(|t| t.read_statistics(device, queue)).unwrap_or_default();
        let budget_ms = self.scene.render.budget_ms;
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
            rss_mib: crate::budget::resident_memory_mib(),
        };
        MeasuredFrame { record, stats, counts }
    }

    /// Renders frame `k` with every forest tile it needs streamed in first (not a few a
    /// frame) and its shadow maps drawn for it, as a single frame out of sequence should look;
    /// returns its colour. A kept map may lag a flight by a few tolerances of the sun while its
    /// successor is drawn, and after a jump it could scroll over instead, with the sun of the
    /// last frame rendered (at a low sun the hills' long shadows show it).
    pub fn settled_frame(&mut self, k: u64) -> image::RgbaImage {
        self.renderer.stream_forest_now(self.scene, &self.scene.frame_input(k));
        self.renderer.invalidate_shadows();
        self.frame(k);
        self.image()
    }

    /// The colour of the last frame rendered.
    pub fn image(&self) -> image::RgbaImage {
        self.target.read_image(&self.ctx.device)
    }
}

/// Renders `scene`'s flythrough and writes `budget.json`; returns the report.
/// `lightfields` holds one light field per species (empty when trees are drawn as geometry).
///
/// When `opts.stop` is set, the frame in flight is finished and `budget.json` is written for
/// the frames done, marked interrupted. With `opts.resume`, the interrupted run in `out_dir`
/// is continued: a frame depends on the frames before it (the shadow maps are refreshed in
/// bands and scrolled, the forest streams in), so the frames it did are rendered again, for
/// that state, without being written (but for any whose PNG is missing), and the frames after
/// them come out byte for byte as an uninterrupted run's. Their records are the first run's.
pub fn fly(ctx: &GpuContext, scene: &Scene, lightfields: &[LightFieldBake], opts: &FlyOptions) -> Result<BudgetReport, FlyError> {
    std::fs::create_dir_all(&opts.out_dir).map_err(write_err(&opts.out_dir))?;
    let size = opts.size.unwrap_or(scene.render.size);
    let frame_count = match opts.frames {
        Some(n) if opts.looped => n,
        Some(n) => n.min(scene.frame_count),
        None => scene.frame_count,
    };
    let shown = |k: u64| if opts.looped { k % scene.frame_count.max(1) } else { k };
    let budget_ms = scene.render.budget_ms;
    let mut flight = Flight::new(ctx, scene, lightfields, size, opts.trees, false);
    let done = if opts.resume { interrupted_run(&opts.out_dir, scene, size, flight.trees_mode_name())?.frames } else { Vec::new() };
    let resumed_at = opts.resume.then_some(done.len() as u64);
    let stopped = || opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
    let mut interrupted = false;
    let bar = if opts.progress && frame_count > 30 {
        indicatif::ProgressBar::new(frame_count)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut frames = Vec::with_capacity(frame_count.min(scene.frame_count) as usize);
    // The recording starts with the first view's forest whole, as a simulator's start-up
    // would: the per-frame limit on new tiles keeps a flight free of hitches, but a first
    // frame made under it would show only the nearest 64 tiles.
    if frame_count > 0 {
        flight.renderer.stream_forest_now(scene, &scene.frame_input(0));
    }
    let mut done = done.into_iter();
    for k in 0..frame_count {
        if stopped() {
            interrupted = true;
            break;
        }
        let measured = flight.frame_showing(k, shown(k)).record;
        let path = opts.out_dir.join(format!("frame_{k:05}.png"));
        if let Some(record) = done.next() {
            // Rendered again for the state it leaves; written only where the first run's
            // frame is missing.
            frames.push(record);
            if opts.write_png && !path.exists() {
                write_png(&path, &flight.image())?;
            }
            bar.inc(1);
            continue;
        }
        let record = measured;
        if record.over_budget {
            let (part, part_ms) = record.costliest();
            let wall_ms = record.wall_ms;
            bar.suspend(|| {
                tracing::warn!(
                    "frame {k} over budget: {wall_ms:.2} ms > {budget_ms:.2} ms (costliest: {part} {part_ms:.2} ms)"
                )
            });
        }
        frames.push(record);
        if opts.write_png {
            write_png(&path, &flight.image())?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let report = BudgetReport {
        adapter: ctx.info.clone(),
        scenario: scene.name.clone(),
        size: [size.0, size.1],
        trees_mode: flight.trees_mode_name().into(),
        dt_s: scene.dt_s,
        budget_ms,
        summary: Summary::of(&frames),
        frames,
        interrupted,
        resumed_at_frame: resumed_at,
    };
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    write_whole(&opts.out_dir.join("budget.json"), &json)?;
    Ok(report)
}
