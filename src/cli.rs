//! The command line's shape: subcommands, flags and the parsers of their values (clap). What
//! each command does is in main.rs.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use sylva::scenario::{self, TreeMode};

#[derive(Parser)]
#[command(name = "sylva", version, about = "Real-time forest rendering for flight simulators")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Render a scenario's flythrough headless at its fixed timestep: PNG frames and budget.json.
    Fly {
        /// The scenario file (RON).
        scenario: PathBuf,
        /// Output folder [default: out/<scenario name>/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render only the first N frames.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        frames: Option<u64>,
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
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH such as 640x360, got {s:?}"))?;
    let side = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("{v:?} is not a pixel count: {e}"));
    scenario::check_image_size(side(w)?, side(h)?)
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

