//! The headless flythrough host: renders frame k at simulation time k·dt, writes PNG frames and
//! measures every frame against the budget.

use super::headless::{HeadlessTarget, COLOR_FORMAT};
use crate::budget::shard::run_files;
use crate::budget::{read_frame_log, write_budget_json, BudgetHeader, FrameLog, FrameRecord, FrameSelection, GpuTimer, PipelineCounts, SummaryBuilder};
use crate::gpu::GpuContext;
use crate::lightfield::SpeciesLightFields;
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
    /// Which frames: the first N, a range A..B, or a shard (default: all). A run of a range
    /// or a shard writes `budget-A-B.json` and `frames-A-B.jsonl` (see `budget::shard`).
    pub frames: Option<FrameSelection>,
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
    /// The light fields the renderer was given and where each came from, for `budget.json`.
    pub light_fields: Vec<crate::budget::LightFieldUse>,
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

/// Writes `budget.json` at `path` from `header` and the frame log at `log`, through a
/// temporary name, as `write_png` does.
fn write_budget(path: &Path, header: &BudgetHeader, log: &Path) -> Result<(), FlyError> {
    let part = part_path(path);
    let file = std::fs::File::create(&part).map_err(write_err(&part))?;
    write_budget_json(&mut std::io::BufWriter::new(file), header, log).map_err(write_err(&part))?;
    std::fs::rename(&part, path).map_err(write_err(path))
}

/// Writes a merged report as `dir/frames.jsonl` and `dir/budget.json` (see
/// `budget::shard::merge`).
pub fn write_merged(dir: &Path, report: &crate::budget::BudgetReport) -> Result<(), FlyError> {
    let (budget, log_path) = run_files(dir, None);
    let mut log = FrameLog::create(&log_path).map_err(write_err(&log_path))?;
    for frame in &report.frames {
        log.push(frame).map_err(write_err(&log_path))?;
    }
    write_budget(&budget, &report.header, &log_path)
}

/// The frames done by the interrupted run that `--resume` continues: its budget file (`budget`)
/// names its scenario, size, tree mode and frames, which must be this run's, and its frame log
/// (`log`) its frames, from `start` on. The budget is written marked interrupted when a run
/// starts, so a run killed outright (SIGKILL, a power cut) can be resumed too, from the records
/// its log holds.
fn interrupted_run(budget: &Path, log: &Path, scene: &Scene, size: (u32, u32), trees_mode: &str, range: [u64; 2]) -> Result<Vec<FrameRecord>, FlyError> {
    let fail = |message: String| FlyError::Resume { path: budget.to_owned(), message };
    let file = std::fs::File::open(budget).map_err(|e| fail(e.to_string()))?;
    // The header alone: its frames, if any, are read from the log.
    let head: BudgetHeader = serde_json::from_reader(std::io::BufReader::new(file)).map_err(|e| fail(format!("not a budget.json: {e}")))?;
    if !head.interrupted {
        return Err(fail("that run was not interrupted: nothing to resume".into()));
    }
    if (head.scenario.as_str(), head.size, head.trees_mode.as_str(), head.dt_s) != (scene.name.as_str(), [size.0, size.1], trees_mode, scene.dt_s) {
        return Err(fail(format!(
            "that run is of scenario {} at {}x{}, trees {}, dt {} s; this one of {} at {}x{}, trees {trees_mode}, dt {} s",
            head.scenario, head.size[0], head.size[1], head.trees_mode, head.dt_s, scene.name, size.0, size.1, scene.dt_s
        )));
    }
    if head.frame_range.is_some_and(|r| r != range) {
        return Err(fail(format!("that run is of frames {:?}, this one of {range:?}: give the same --frames or --shard", head.frame_range.unwrap_or_default())));
    }
    let frames = read_frame_log(log).map_err(|e| FlyError::Resume { path: log.to_owned(), message: e.to_string() })?;
    if !frames.iter().enumerate().all(|(k, f)| f.index == range[0] + k as u64) {
        return Err(FlyError::Resume { path: log.to_owned(), message: format!("its frames are not frames {}, {}, … in order", range[0], range[0] + 1) });
    }
    Ok(frames)
}

/// Removes the `.part` files a run killed mid-write left in `dir` (its frames are written
/// again, and budget.json at the end).
fn remove_parts(dir: &Path) {
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".part") && (name.starts_with("frame_") || name.starts_with("budget")) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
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
    pub fn new(ctx: &'a GpuContext, scene: &'a Scene, lightfields: &(impl SpeciesLightFields + ?Sized), size: (u32, u32), trees: Option<TreeMode>, statistics: bool) -> Self {
        let (device, queue) = (&ctx.device, &ctx.queue);
        let trees_mode = trees.unwrap_or(scene.render.trees);
        let renderer = Renderer::with_tree_mode(device, queue, scene, lightfields, COLOR_FORMAT, trees_mode);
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

    /// Brings the renderer to the state frame `k` (showing `shown`) leaves, without drawing it
    /// (see `Renderer::advance`).
    pub fn advance(&mut self, shown: u64) {
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        let input = self.scene.frame_input(shown);
        let mut encoder = device.create_command_encoder(&Default::default());
        self.renderer.advance(queue, &mut encoder, self.scene, &input, &self.target.targets());
        queue.submit([encoder.finish()]);
        // One frame's work in flight at a time, as when frames are drawn.
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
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

/// Renders `scene`'s flythrough, logs each frame's record to `frames.jsonl` as it is made, and
/// writes `budget.json` from that log at the end; returns the report's header and summary.
/// `lightfields` holds each species' light field by its index (none for a species no tree uses).
/// The records are not kept in memory, so a recording of any length holds the memory of its
/// renderer and 8 bytes a frame for the summary's percentiles.
///
/// When `opts.stop` is set, the frame in flight is finished and `budget.json` is written for
/// the frames done, marked interrupted. With `opts.resume`, the interrupted run in `out_dir`
/// is continued: a frame depends on the frames before it (the shadow maps are refreshed in
/// bands and scrolled, the forest streams in), so the renderer is advanced through the frames
/// it did for that state (see `Renderer::advance`; any whose PNG is missing is drawn and
/// written), and the frames after them come out byte for byte as an uninterrupted run's. Their
/// records are the first run's. A range or a shard that starts at frame A is advanced through
/// frames 0 to A − 1 in the same way.
pub fn fly(ctx: &GpuContext, scene: &Scene, lightfields: &(impl SpeciesLightFields + ?Sized), opts: &FlyOptions) -> Result<BudgetHeader, FlyError> {
    std::fs::create_dir_all(&opts.out_dir).map_err(write_err(&opts.out_dir))?;
    let size = opts.size.unwrap_or(scene.render.size);
    // Frames `start..end` are recorded; those before `start` are rendered for the state they
    // leave (see below), as a resumed run's frames done are.
    let (start, end) = match opts.frames {
        Some(FrameSelection::First(n)) if opts.looped => (0, n),
        Some(selection) => selection.frames_of(scene.frame_count),
        None => (0, scene.frame_count),
    };
    let part = opts.frames.is_some_and(FrameSelection::is_part).then_some((start, end));
    let (budget_path, log_path) = run_files(&opts.out_dir, part);
    let shown = |k: u64| if opts.looped { k % scene.frame_count.max(1) } else { k };
    let budget_ms = scene.render.budget_ms;
    let mut flight = Flight::new(ctx, scene, lightfields, size, opts.trees, false);
    let done = if opts.resume { interrupted_run(&budget_path, &log_path, scene, size, flight.trees_mode_name(), [start, end])? } else { Vec::new() };
    if opts.resume {
        remove_parts(&opts.out_dir);
    }
    let resumed_at = opts.resume.then_some(start + done.len() as u64);
    let stopped = || opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
    let mut interrupted = false;
    let bar = if opts.progress && end > 30 {
        indicatif::ProgressBar::new(end)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut header = BudgetHeader {
        adapter: ctx.info.clone(),
        scenario: scene.name.clone(),
        size: [size.0, size.1],
        trees_mode: flight.trees_mode_name().into(),
        dt_s: scene.dt_s,
        budget_ms,
        summary: SummaryBuilder::default().finish(),
        // Until the run ends: a run killed outright is resumable from its log.
        interrupted: true,
        resumed_at_frame: resumed_at,
        frame_range: Some([start, end]),
        host: crate::budget::host_name(),
        merged_from: Vec::new(),
        resources: crate::budget::Resources { pipelines: Vec::new(), light_fields: opts.light_fields.clone() },
    };
    let mut log = FrameLog::create(&log_path).map_err(write_err(&log_path))?;
    write_budget(&budget_path, &header, &log_path)?;
    // The recording starts with the first view's forest whole, as a simulator's start-up
    // would: the per-frame limit on new tiles keeps a flight free of hitches, but a first
    // frame made under it would show only the nearest 64 tiles.
    if end > start {
        flight.renderer.stream_forest_now(scene, &scene.frame_input(0));
    }
    let mut done = done.into_iter();
    for k in 0..end {
        if stopped() {
            interrupted = true;
            break;
        }
        if k < start {
            // Before the range: only the state it leaves (streamed tiles, shadow maps), neither
            // drawn, written nor recorded.
            flight.advance(shown(k));
            bar.inc(1);
            continue;
        }
        let path = opts.out_dir.join(format!("frame_{k:05}.png"));
        if let Some(record) = done.next() {
            // Done by the run resumed: advanced through for the state it leaves, and drawn and
            // written only where that run's frame is missing.
            log.push(&record).map_err(write_err(&log_path))?;
            if opts.write_png && !path.exists() {
                flight.frame_showing(k, shown(k));
                write_png(&path, &flight.image())?;
            } else {
                flight.advance(shown(k));
            }
            bar.inc(1);
            continue;
        }
        let measured = flight.frame_showing(k, shown(k)).record;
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
        log.push(&record).map_err(write_err(&log_path))?;
        if opts.write_png {
            write_png(&path, &flight.image())?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    header.resources.pipelines = flight.renderer.pipeline_names();
    header.summary = log.finish();
    header.interrupted = interrupted;
    write_budget(&budget_path, &header, &log_path)?;
    Ok(header)
}
