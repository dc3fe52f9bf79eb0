//! The command line's shape: subcommands, flags and the parsers of their values (clap). What
//! each command does is in main.rs.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use sylva::budget::FrameSelection;
use sylva::scenario::{self, TreeMode};

#[derive(Parser)]
#[command(name = "sylva", version, about = "Real-time forest rendering for flight simulators")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// What `sylva budget` does.
#[derive(Subcommand)]
pub enum BudgetAction {
    /// Merge parts into DIR/budget.json and DIR/frames.jsonl: the parts' budget-A-B.json files,
    /// or folders holding them; they must cover the flythrough from frame 0 without gaps.
    Merge {
        /// Part budget files, or folders of them.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Output folder [default: the first part's folder].
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
pub enum Command {
    /// The frame-budget regression gate: measure a flythrough in calibration units with its
    /// work counters (bench.json); `compare` judges a run against a baseline, `bless` stores one.
    Bench(BenchArgs),
    /// Render a scenario's flythrough headless at its fixed timestep: PNG frames and budget.json.
    Fly {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Output folder [default: out/<scenario name>/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render only the first N frames (with --loop, N frames in all; at most 1,000,000),
        /// or with A..B frames A to B − 1 (a part: budget-A-B.json, see `sylva budget merge`).
        #[arg(long, value_parser = FrameSelection::parse_frames)]
        frames: Option<FrameSelection>,
        /// Render the I-th (from 0) of N contiguous parts of the flythrough, e.g. 2/3.
        #[arg(long, value_parser = FrameSelection::parse_shard, conflicts_with_all = ["frames", "looped"])]
        shard: Option<FrameSelection>,
        /// Take --shard from the batch system: SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT (a
        /// Slurm job array), or JOB_COMPLETION_INDEX of JOB_COMPLETIONS (a Kubernetes Indexed Job).
        #[arg(long, conflicts_with_all = ["frames", "shard", "looped"])]
        shard_from_env: bool,
        /// Image size WxH, overriding the scenario's (e.g. 640x360).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Do not write PNG frames (budget.json is still written).
        #[arg(long)]
        no_png: bool,
        /// GPU adapter: part of its name, or a backend ("vulkan", "gl"). Also SYLVA_ADAPTER.
        #[arg(long)]
        adapter: Option<String>,
        /// How trees are drawn: geometry, billboard, iterative, raycast or hybrid
        /// [default: the scenario's, hybrid].
        #[arg(long, value_parser = TreeMode::parse)]
        trees: Option<TreeMode>,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Continue the interrupted run in DIR (its budget.json says where it stopped), with
        /// the same scenario, size and tree mode; the frames come out as an uninterrupted run's.
        #[arg(long, value_name = "DIR", conflicts_with = "out")]
        resume: Option<PathBuf>,
        /// Fly the flythrough over and over, for --frames frames in all (a soak: each frame's
        /// resident memory is in budget.json).
        #[arg(long = "loop")]
        looped: bool,
    },
    /// Join the budgets of a recording's parts (`fly --shard`, `--frames A..B`) into one.
    Budget {
        #[command(subcommand)]
        action: BudgetAction,
    },
    /// Bake the light fields of the scenario's species into the cache (skipped when cached).
    Bake {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// GPU adapter, as for `fly`.
        #[arg(long)]
        adapter: Option<String>,
    },
    /// Measure the trees' rendering: see `sylva report error-vs-time --help`.
    Report {
        #[command(subcommand)]
        kind: ReportKind,
    },
    /// Export the trees the scenario's forest places, as CSV: x, y, z, species, height, yaw.
    Scatter {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// The CSV file to write.
        #[arg(long)]
        csv: PathBuf,
        /// Only trees in x0,y0,x1,y1 (metres) [default: the whole terrain].
        #[arg(long, value_parser = parse_region, allow_hyphen_values = true)]
        region: Option<(f64, f64, f64, f64)>,
    },
    /// Print what a flight of the scenario will build and run, and what it leaves out and why,
    /// without rendering: passes, pipelines, tree modes, light fields, GPU memory, and per
    /// range of frames the passes skipped.
    Plan {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Image size WxH, overriding the scenario's (the view's aspect decides what is seen).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// How trees are drawn, as for `fly`.
        #[arg(long, value_parser = TreeMode::parse)]
        trees: Option<TreeMode>,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
    },
    /// Export the flythrough as a flight track (CSV) that `flythrough: Track(path: ...)`
    /// replays: latitude, longitude and altitude where the terrain has `geo`, else metres.
    Track {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// The CSV file to write.
        #[arg(long)]
        csv: PathBuf,
        /// Rows per second of simulation time, in (0, 1000].
        #[arg(long, default_value_t = 10.0, value_parser = parse_rate_hz)]
        rate_hz: f64,
    },
    /// Open a window on a scenario: fly freely or follow the flythrough, with a panel of
    /// frame times and controls; saving the scenario, a file it uses or a shader reloads it.
    View {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Window size WxH [default: the scenario's].
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// How trees are drawn, as for `fly` (the panel switches it too).
        #[arg(long, value_parser = TreeMode::parse)]
        trees: Option<TreeMode>,
        /// Flythrough time to start at, seconds.
        #[arg(long, default_value_t = 0.0, value_parser = parse_time)]
        time: f64,
        /// Start with the flythrough paused.
        #[arg(long)]
        paused: bool,
        /// Start with the panel hidden, the view filling the window (Tab shows the panel).
        #[arg(long)]
        no_panel: bool,
        /// Quit after this many frames.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        frames: Option<u64>,
        /// Quit after this many seconds.
        #[arg(long, value_parser = parse_seconds)]
        exit_after: Option<f64>,
        /// Save the last frame, panel included, as PNG on quitting.
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Hot-reload shaders from this copy of sylva's shaders/ folder
        /// [default: ./shaders when it holds sylva's shaders].
        #[arg(long)]
        shaders: Option<PathBuf>,
        /// Draw with the built-in shaders and do not watch any shader folder.
        #[arg(long, conflicts_with = "shaders")]
        no_shader_reload: bool,
        /// Do not wait for the display between frames (to measure the frame rate).
        #[arg(long)]
        no_vsync: bool,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// GPU adapter, as for `fly`.
        #[arg(long)]
        adapter: Option<String>,
    },
    /// Watch a scenario headless: reload it whenever it or a file it references is saved, and
    /// write DIR/preview.png after each successful reload.
    Watch {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Folder of preview.png [default: out/<scenario file stem>/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Preview size WxH [default: the scenario's].
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// The flythrough frame the preview shows.
        #[arg(long, default_value_t = 0)]
        frame: u64,
        /// How trees are drawn, as for `fly`.
        #[arg(long, value_parser = TreeMode::parse)]
        trees: Option<TreeMode>,
        /// Stop after this many seconds [default: run until interrupted].
        #[arg(long, value_parser = parse_seconds)]
        exit_after: Option<f64>,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// GPU adapter, as for `fly`.
        #[arg(long)]
        adapter: Option<String>,
    },
    /// Load and validate a scenario and print what it contains.
    Check {
        /// The scenario file (RON).
        scenario: PathBuf,
    },
    /// Print the sun's elevation and azimuth (degrees, azimuth clockwise from north).
    Sun {
        /// Latitude, degrees north.
        #[arg(long, allow_negative_numbers = true, value_parser = parse_latitude)]
        lat: f64,
        /// Longitude, degrees east.
        #[arg(long, allow_negative_numbers = true, value_parser = parse_longitude)]
        lon: f64,
        /// UTC time, RFC 3339 (e.g. 2026-06-21T17:00:00Z).
        #[arg(long, value_parser = scenario::parse_utc)]
        utc: time::OffsetDateTime,
    },
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub action: Option<BenchAction>,
    /// The scenario file (RON) whose flythrough is measured.
    #[arg(required = true)]
    pub scenario: Option<PathBuf>,
    /// Output folder of bench.json [default: out/<scenario name>/bench/].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frames rendered from the start of the flythrough, warm-up included.
    #[arg(long, default_value_t = 240, value_parser = clap::value_parser!(u64).range(2..=1_000_000))]
    pub frames: u64,
    /// Warm-up frames rendered first and dropped (lavapipe compiles shaders in the first frames).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    pub warmup: u64,
    /// Image size WxH, overriding the scenario's.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// How trees are drawn, as for `fly`.
    #[arg(long, value_parser = TreeMode::parse)]
    pub trees: Option<TreeMode>,
    /// Frames between runs of the calibration workload.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub calibrate_every: u64,
    /// Runs of the flythrough, each from a fresh renderer; each frame keeps its fastest run,
    /// so that a stall of the machine in one run does not count as the frame's cost.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub runs: u32,
    /// Also store the run as the baseline, at this path [default: bench/baseline-<adapter>.json].
    #[arg(long, num_args = 0..=1, value_name = "PATH")]
    pub write_baseline: Option<Option<PathBuf>>,
    /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// GPU adapter, as for `fly`.
    #[arg(long)]
    pub adapter: Option<String>,
}

#[derive(Subcommand)]
pub enum BenchAction {
    /// Compare a bench run with a baseline: a row per pass and for the frame, the counters,
    /// and a verdict. Writes compare.json, compare.md and compare.svg. Exit 0: no regression;
    /// 4: a regression; 5: inconclusive; 2: bad input.
    Compare {
        /// The new run's bench.json.
        new: PathBuf,
        /// The baseline's bench.json.
        base: PathBuf,
        /// Slowdown that counts as a regression, e.g. 15%.
        #[arg(long, default_value = "15%", value_parser = parse_percent)]
        threshold: f64,
        /// Robust coefficient of variation of the calibration above which times are not judged.
        #[arg(long, default_value = "5%", value_parser = parse_percent)]
        max_calibration_cv: f64,
        /// Change of the calibration between the runs above which times are not judged, e.g. 10%.
        #[arg(long, default_value = "10%", value_parser = parse_percent)]
        max_calibration_shift: f64,
        /// Output folder [default: the new run's folder].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Store a bench run as the baseline.
    Bless {
        /// The run's bench.json.
        bench: PathBuf,
        /// Where [default: bench/baseline-<adapter>.json, e.g. bench/baseline-lavapipe.json].
        #[arg(long)]
        to: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
pub enum ReportKind {
    /// Reconstruction error against GPU time for every tree mode and setting, per species:
    /// report.json, report.md and error_vs_time.svg.
    ErrorVsTime {
        /// The scenario file (RON); its species and light field settings are measured.
        scenario: PathBuf,
        /// Output folder [default: out/<scenario name>/report/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Image side in pixels.
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(16..=2048))]
        size: u32,
        /// Renders per measurement; the median GPU time is kept.
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100))]
        repeats: u32,
        /// Only each mode's default and three directions (a quick check).
        #[arg(long)]
        quick: bool,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// GPU adapter, as for `fly`.
        #[arg(long)]
        adapter: Option<String>,
    },
    /// Whole frames of the flythrough drawn with impostors and with the trees' meshes under the
    /// same lighting, and their PSNR: frames.json, frames.md and the frames' PNGs.
    AgainstGeometry {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Output folder [default: out/<scenario name>/against-geometry/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Frames measured, spread evenly over the flythrough (first and last included).
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
        frames: u32,
        /// Image size WxH.
        #[arg(long, value_parser = parse_size, default_value = "640x360")]
        size: (u32, u32),
        /// The mode measured against geometry [default: the scenario's, hybrid].
        #[arg(long, value_parser = TreeMode::parse)]
        trees: Option<TreeMode>,
        /// Light field cache folder [default: $SYLVA_CACHE or cache/lightfields].
        #[arg(long)]
        cache: Option<PathBuf>,
        /// GPU adapter, as for `fly`.
        #[arg(long)]
        adapter: Option<String>,
    },
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH such as 640x360, got {s:?}"))?;
    let side = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("{v:?} is not a pixel count: {e}"));
    scenario::check_image_size(side(w)?, side(h)?)
}

/// A percentage: "15%" or "15" (percent), in (0, 1000] %; returned as a fraction.
fn parse_percent(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().trim_end_matches('%').trim().parse().map_err(|e| format!("{s:?} is not a percentage: {e}"))?;
    if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
        return Err(format!("must be a percentage in (0, 1000], got {s}"));
    }
    Ok(v / 100.0)
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{s:?} is not a number of seconds: {e}"))?;
    if !(v.is_finite() && v > 0.0 && v <= 1e7) {
        return Err(format!("must be a number of seconds in (0, 10000000], got {s}"));
    }
    Ok(v)
}

fn parse_time(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{s:?} is not a number of seconds: {e}"))?;
    if !(v.is_finite() && (0.0..=1e7).contains(&v)) {
        return Err(format!("must be a number of seconds in [0, 10000000], got {s}"));
    }
    Ok(v)
}

fn parse_region(s: &str) -> Result<(f64, f64, f64, f64), String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?} is not a number: {e}"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x0, y0, x1, y1] if v.iter().all(|c| c.is_finite()) && x0 < x1 && y0 < y1 => Ok((x0, y0, x1, y1)),
        _ => Err(format!("expected x0,y0,x1,y1 with x0 < x1 and y0 < y1, got {s:?}")),
    }
}

fn parse_degrees(s: &str, limit: f64) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if !v.is_finite() || v.abs() > limit {
        return Err(format!("must be a finite number of degrees in [-{limit}, {limit}], got {s}"));
    }
    Ok(v)
}

fn parse_latitude(s: &str) -> Result<f64, String> {
    parse_degrees(s, 90.0)
}

fn parse_longitude(s: &str) -> Result<f64, String> {
    parse_degrees(s, 180.0)
}


fn parse_rate_hz(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if !(v > 0.0 && v <= 1000.0) {
        return Err(format!("must be a rate in (0, 1000] rows per second, got {s}"));
    }
    Ok(v)
}
