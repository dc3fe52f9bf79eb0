//! The `sylva` command line: one host of the library. `anyhow` lives only here.
//!
//! Exit codes: 0 ok; 2 the input is wrong (scenario, referenced file, flag); 3 no usable GPU
//! adapter; 1 anything else.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use sylva::app::bake::{cook_scene, default_cache_dir};
use sylva::app::fly::{fly, FlyOptions};
use sylva::scenario::TreeMode;
use sylva::gpu::{self, GpuError};
use sylva::scenario::{self, ScenarioError};
use sylva::scene::{Scene, SceneError};

#[derive(Parser)]
#[command(name = "sylva", version, about = "Real-time forest rendering for flight simulators")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
enum ReportKind {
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

fn parse_region(s: &str) -> Result<(f64, f64, f64, f64), String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?} is not a number: {e}"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x0, y0, x1, y1] if v.iter().all(|c| c.is_finite()) && x0 < x1 && y0 < y1 => Ok((x0, y0, x1, y1)),
        _ => Err(format!("expected x0,y0,x1,y1 with x0 < x1 and y0 < y1, got {s:?}")),
    }
}

/// Most trees `sylva scatter` writes in one export.
const MAX_EXPORT_TREES: f64 = 50_000_000.0;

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

/// Loads a scenario and builds its scene: every input error surfaces here.
fn load_scene(path: &Path) -> anyhow::Result<(scenario::Scenario, Scene)> {
    let scenario = scenario::load_file(path)?;
    let scene = Scene::build(&scenario).map_err(|e| anyhow::Error::new(e).context(path.display().to_string()))?;
    Ok((scenario, scene))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Fly { scenario, out, frames, size, no_png, adapter, trees, cache } => {
            let (_, scene) = load_scene(&scenario)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            // Every tree mode reads the light fields (geometry for the sun's path through crowns).
            let cooked = if !scene.draws_trees() {
                Vec::new()
            } else {
                cook_scene(&ctx, &scene, Some(&cache.unwrap_or_else(default_cache_dir)))?
            };
            let lightfields: Vec<_> = cooked.into_iter().map(|c| c.bake).collect();
            let out_dir = out.unwrap_or_else(|| Path::new("out").join(&scene.name));
            let opts = FlyOptions { out_dir: out_dir.clone(), frames, size, write_png: !no_png, progress: true, trees };
            let report = fly(&ctx, &scene, &lightfields, &opts).context("flythrough failed")?;
            println!("{}", report.summary_text());
            println!("wrote {} frames and budget.json to {}", if no_png { 0 } else { report.frames.len() }, out_dir.display());
        }
        Command::Bake { scenario, cache, adapter } => {
            let (_, scene) = load_scene(&scenario)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            let dir = cache.unwrap_or_else(default_cache_dir);
            for c in cook_scene(&ctx, &scene, Some(&dir))? {
                println!("{}", c.describe());
            }
            println!("cache: {}", dir.display());
        }
        Command::Report { kind: ReportKind::ErrorVsTime { scenario, out, size, repeats, quick, cache, adapter } } => {
            let (_, scene) = load_scene(&scenario)?;
            if scene.species.is_empty() {
                return Err(anyhow::Error::new(InputError(format!("{}: the scenario declares no species to measure", scenario.display()))));
            }
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            sylva::app::bake::check_views(&ctx, &scene)?;
            let out_dir = out.unwrap_or_else(|| Path::new("out").join(&scene.name).join("report"));
            let options = sylva::report::ReportOptions { size, repeats, quick };
            let images = out_dir.join("images");
            let report = sylva::report::error_vs_time(&ctx, &scene, options, Some(&cache.unwrap_or_else(default_cache_dir)), Some(&images));
            std::fs::create_dir_all(&out_dir).with_context(|| out_dir.display().to_string())?;
            let write = |name: &str, text: String| std::fs::write(out_dir.join(name), text).with_context(|| out_dir.join(name).display().to_string());
            write("report.json", serde_json::to_string_pretty(&report)?)?;
            write("report.md", report.markdown())?;
            write("error_vs_time.svg", sylva::report::plot::svg(&report))?;
            println!("{}", report.markdown());
            println!("wrote report.json, report.md and error_vs_time.svg to {}", out_dir.display());
        }
        Command::Scatter { scenario, csv, region } => {
            let (_, scene) = load_scene(&scenario)?;
            let hm = &scene.terrain.heightmap;
            let (lo, hi) = match region {
                Some((x0, y0, x1, y1)) => (glam::DVec2::new(x0, y0), glam::DVec2::new(x1, y1)),
                None => (hm.origin, hm.origin + hm.size()),
            };
            let expected = sylva::forest::scatter::expected_count(&scene.forest, lo, hi);
            if expected > MAX_EXPORT_TREES {
                return Err(anyhow::Error::new(InputError(format!(
                    "the region holds up to {expected:.0} trees, more than the {MAX_EXPORT_TREES} one export may write: narrow it with --region"
                ))));
            }
            let trees = sylva::forest::scatter::trees_in_region(&scene.forest, hm, lo, hi);
            let mut out = String::from("x,y,z,species,height,yaw\n");
            for t in &trees {
                use std::fmt::Write;
                let _ = writeln!(out, "{:.3},{:.3},{:.3},{},{:.3},{:.2}", t.base.x, t.base.y, t.base.z, scene.species[t.species].name, t.height, t.yaw_deg);
            }
            std::fs::write(&csv, out).with_context(|| csv.display().to_string())?;
            println!("wrote {} trees in [{:.0}, {:.0}]..[{:.0}, {:.0}] to {}", trees.len(), lo.x, lo.y, hi.x, hi.y, csv.display());
        }
        Command::View { scenario, size, trees, frames, exit_after, screenshot, shaders, no_shader_reload, no_vsync, cache, adapter } => {
            scenario::load_file(&scenario)?;
            let shader_dir = if no_shader_reload {
                None
            } else {
                shaders.or_else(|| {
                    let here = PathBuf::from("shaders");
                    sylva::render::ShaderSet::file_names().all(|f| here.join(f).is_file()).then_some(here)
                })
            };
            if let Some(dir) = &shader_dir {
                println!("shaders: hot-reloading from {}", dir.display());
            }
            let opts = sylva::app::viewer::ViewOptions {
                size,
                trees,
                frames,
                exit_after: exit_after.map(std::time::Duration::from_secs_f64),
                screenshot,
                shader_dir,
                adapter,
                vsync: !no_vsync,
                cache_dir: Some(cache.unwrap_or_else(default_cache_dir)),
            };
            let summary = sylva::app::viewer::view(&scenario, opts)?;
            println!("{summary}");
        }
        Command::Watch { scenario, out, size, frame, trees, exit_after, cache, adapter } => {
            // Fail on a bad scenario before starting the GPU, with exit code 2.
            scenario::load_file(&scenario)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            let stem = scenario.file_stem().map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
            let opts = sylva::app::watch::WatchOptions {
                out_dir: out.unwrap_or_else(|| Path::new("out").join(stem)),
                size,
                frame,
                trees,
                exit_after: exit_after.map(std::time::Duration::from_secs_f64),
                cache_dir: Some(cache.unwrap_or_else(default_cache_dir)),
            };
            sylva::app::watch::watch(&ctx, &scenario, &opts)?;
        }
        Command::Check { scenario } => {
            let (scenario, scene) = load_scene(&scenario)?;
            println!("{}", scenario.summary());
            let hm = &scene.terrain.heightmap;
            let (lo, hi) = hm.height_bounds();
            println!(
                "  heightmap {}×{} samples, {:.1} × {:.1} m apart, heights {lo:.1}..{hi:.1} m, {} chunks",
                hm.width,
                hm.height,
                hm.spacing.x,
                hm.spacing.y,
                scene.terrain.chunks.chunks_x * scene.terrain.chunks.chunks_y
            );
            println!("ok");
        }
        Command::Sun { lat, lon, utc } => {
            let p = sylva::sun::solar_position(lat, lon, utc);
            println!("elevation_deg: {:.4}", p.elevation_deg);
            println!("azimuth_deg: {:.4}", p.azimuth_deg);
        }
    }
    Ok(())
}

/// A wrong request that clap cannot see (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct InputError(String);

/// Exit code for an error: input errors 2, no adapter 3, else 1.
fn exit_code(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        let input = cause.is::<ScenarioError>()
            || cause.is::<SceneError>()
            || cause.is::<InputError>()
            || cause.is::<sylva::app::bake::TooManyViews>()
            || cause.is::<sylva::app::live::LoadError>()
            || matches!(cause.downcast_ref(), Some(sylva::app::watch::WatchFailure::Load(_)))
            || matches!(cause.downcast_ref(), Some(sylva::app::viewer::ViewError::Load(_)));
        if input {
            return 2;
        }
        if cause.is::<GpuError>() || matches!(cause.downcast_ref(), Some(sylva::app::viewer::ViewError::Gpu(_))) {
            return 3;
        }
    }
    1
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(exit_code(&err))
        }
    }
}
