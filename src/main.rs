//! The `sylva` command line: one host of the library. `anyhow` lives only here.
//!
//! Exit codes: 0 ok; 2 the input is wrong (scenario, referenced file, flag); 3 no usable GPU
//! adapter; 1 anything else.

mod bench_command;
mod cli;

use anyhow::Context;
use clap::Parser;
use cli::{BudgetAction, Cli, Command, ReportKind};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use sylva::app::bake::{cook_scene, default_cache_dir};
use sylva::app::fly::{fly, FlyOptions};
use sylva::gpu::{self, GpuError};
use sylva::scenario::{self, ScenarioError, TreeMode};
use sylva::scene::{Scene, SceneError};

/// Most trees `sylva scatter` writes in one export.
const MAX_EXPORT_TREES: f64 = 50_000_000.0;

/// Loads a scenario and builds its scene: every input error surfaces here.
fn load_scene(path: &Path) -> anyhow::Result<(scenario::Scenario, Scene)> {
    let scenario = scenario::load_file(path)?;
    let scene = build_scene(path, &scenario)?;
    Ok((scenario, scene))
}

/// Builds the scene of `scenario`, loaded from `path` (named in its errors).
fn build_scene(path: &Path, scenario: &scenario::Scenario) -> anyhow::Result<Scene> {
    Scene::build(scenario).map_err(|e| anyhow::Error::new(e).context(path.display().to_string()))
}

/// What a flythrough host starts with: the scene, the GPU, each species' light field (none for
/// a species no tree uses), the output folder, and where each light field came from.
type Flight = (Scene, gpu::GpuContext, Vec<Option<sylva::lightfield::LightFieldBake>>, PathBuf, Vec<sylva::budget::LightFieldUse>);

/// Loads a scenario, opens the GPU (printing the adapter) and cooks the light fields its trees
/// need drawn as `trees` (the scenario's mode without it), through the cache. `out_dir_for`
/// checks the run's flags against the scene and names its output folder, before the GPU
/// starts.
fn open_flight(
    scenario: &Path,
    adapter: Option<&str>,
    cache: Option<PathBuf>,
    trees: Option<TreeMode>,
    out_dir_for: impl FnOnce(&Scene) -> anyhow::Result<PathBuf>,
) -> anyhow::Result<Flight> {
    let (_, scene) = load_scene(scenario)?;
    let out_dir = out_dir_for(&scene)?;
    writable_dir(&out_dir)?;
    let ctx = gpu::create_headless(adapter)?;
    println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
    // Every impostor mode reads the light fields. Meshes alone need none: they find the sun's
    // path through their crowns in the shadow map instead.
    let cooked = if !scene.draws_trees() {
        Vec::new()
    } else if trees.unwrap_or(scene.render.trees) == TreeMode::Geometry {
        tracing::info!("light fields: none baked, the trees are drawn as meshes");
        scene.species.iter().map(|_| None).collect()
    } else {
        cook_scene(&ctx, &scene, Some(&cache.unwrap_or_else(default_cache_dir)))?
    };
    let uses = cooked.iter().flatten().map(|c| sylva::budget::LightFieldUse { species: c.species.clone(), from_cache: c.report.from_cache }).collect();
    let lightfields = cooked.into_iter().map(|c| c.map(|c| c.bake)).collect();
    Ok((scene, ctx, lightfields, out_dir, uses))
}

/// Makes the output folder `dir` and checks that a file can be written in it, before any
/// work: a folder that cannot be written is a wrong flag (exit 2), found before the GPU starts
/// or a light field bakes, not after the flight.
pub fn writable_dir(dir: &Path) -> Result<(), InputError> {
    let fail = |e: std::io::Error| InputError(format!("--out {}: cannot write there: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(format!(".sylva-write-check-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(fail)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Runs the command; returns the exit code of a run that completed (0, or `bench
/// compare`'s verdict).
fn run(cli: Cli) -> anyhow::Result<u8> {
    match cli.command {
        Command::Bench(args) => return bench_command::run(args),
        Command::Fly { scenario, out, frames, shard, shard_from_env, size, no_png, adapter, trees, cache, resume, looped } => {
            let resuming = resume.is_some();
            if looped && matches!(frames, Some(sylva::budget::FrameSelection::Range(..))) {
                return Err(InputError("--loop flies N frames in all (--frames N), not a range".into()).into());
            }
            let from_env = shard_from_env.then(|| sylva::budget::FrameSelection::from_env(|k| std::env::var(k).ok())).transpose().map_err(InputError)?;
            let frames = from_env.or(shard).or(frames);
            let out = resume.or(out);
            let (scene, ctx, lightfields, out_dir, light_fields) = open_flight(&scenario, adapter.as_deref(), cache, trees, |s| {
                // Checked before the GPU starts: a range past the flythrough's end is a wrong flag.
                if let Some(sylva::budget::FrameSelection::Range(a, _)) = frames
                    && a >= s.frame_count
                {
                    return Err(InputError(format!("--frames {a}..: the flythrough has {total} frames (0..{total})", total = s.frame_count)).into());
                }
                Ok(out.unwrap_or_else(|| Path::new("out").join(&s.name)))
            })?;
            // SIGINT or SIGTERM: the frame in flight is finished and budget.json written.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let flag = stop.clone();
            if let Err(e) = ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::SeqCst)) {
                tracing::warn!("cannot catch SIGINT and SIGTERM ({e}): an interrupted run will leave no budget.json");
            }
            let opts = FlyOptions { out_dir: out_dir.clone(), frames, size, write_png: !no_png, progress: true, trees, resume: resuming, looped, stop: Some(stop), light_fields };
            let report = fly(&ctx, &scene, &lightfields, &opts).context("flythrough failed")?;
            println!("{}", report.summary_text());
            let [first, end] = report.frame_range.unwrap_or_default();
            let part = frames.is_some_and(sylva::budget::FrameSelection::is_part).then_some((first, end));
            let (budget, log) = sylva::budget::shard::run_files(&out_dir, part);
            println!("wrote {} frames (frames {first}..{end}), {} and {}", if no_png { 0 } else { report.summary.frames }, log.display(), budget.display());
            if report.interrupted {
                println!(
                    "interrupted after {} frames; continue with: sylva fly {} --resume {} (and the same --frames or --shard, --size and --trees)",
                    report.summary.frames,
                    scenario.display(),
                    out_dir.display()
                );
                return Ok(INTERRUPTED_EXIT);
            }
        }
        Command::Budget { action: BudgetAction::Merge { parts, out } } => {
            let report = sylva::budget::shard::merge(&parts).map_err(|e| InputError(e.to_string()))?;
            let dir = out.unwrap_or_else(|| parts[0].parent().filter(|_| parts[0].is_file()).map_or_else(|| parts[0].clone(), Path::to_owned));
            std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
            sylva::app::fly::write_merged(&dir, &report).with_context(|| dir.display().to_string())?;
            println!("{}", report.header.summary_text());
            println!("merged {} parts, frames 0..{}, into {}", report.header.merged_from.len(), report.frames.len(), dir.join("budget.json").display());
        }
        Command::Bake { scenario, cache, adapter } => {
            let (_, scene) = load_scene(&scenario)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            let dir = cache.unwrap_or_else(default_cache_dir);
            for (s, c) in scene.species.iter().zip(cook_scene(&ctx, &scene, Some(&dir))?) {
                match c {
                    Some(c) => println!("{}", c.describe()),
                    None => println!("{}: no tree uses it, not baked", s.name),
                }
            }
            println!("cache: {}", dir.display());
        }
        Command::Report { kind: ReportKind::ErrorVsTime { scenario, out, size, repeats, quick, cache, adapter } } => {
            let (_, scene) = load_scene(&scenario)?;
            if scene.species.is_empty() {
                return Err(anyhow::Error::new(InputError(format!("{}: the scenario declares no species to measure", scenario.display()))));
            }
            let out_dir = out.unwrap_or_else(|| Path::new("out").join(&scene.name).join("report"));
            writable_dir(&out_dir)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            sylva::app::bake::check_views(&ctx, &scene)?;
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
        Command::Report { kind: ReportKind::AgainstGeometry { scenario, out, frames, size, trees, cache, adapter } } => {
            // The report compares impostors against meshes lit alike, so it cooks the light
            // fields whatever mode it measures: an impostor mode stands for that here.
            let (scene, ctx, lightfields, out_dir, _) =
                open_flight(&scenario, adapter.as_deref(), cache, Some(TreeMode::Hybrid), |s| Ok(out.unwrap_or_else(|| Path::new("out").join(&s.name).join("against-geometry"))))?;
            if !scene.draws_trees() {
                return Err(anyhow::Error::new(InputError(format!("{}: the scenario draws no trees to measure", scenario.display()))));
            }
            let trees = trees.unwrap_or(scene.render.trees);
            let report = sylva::report::frames::against_geometry(&ctx, &scene, &lightfields, size, frames, trees, Some(&out_dir.join("images")))
                .with_context(|| out_dir.display().to_string())?;
            let write = |name: &str, text: String| std::fs::write(out_dir.join(name), text).with_context(|| out_dir.join(name).display().to_string());
            write("frames.json", serde_json::to_string_pretty(&report)?)?;
            write("frames.md", report.markdown())?;
            println!("{}", report.markdown());
            println!("wrote frames.json, frames.md and the frames' PNGs to {}", out_dir.display());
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
        Command::Plan { scenario, size, trees, cache } => {
            let (loaded, estimate) = scenario::load_estimated(&scenario)?;
            let scene = build_scene(&scenario, &loaded)?;
            let size = size.unwrap_or(scene.render.size);
            let mode = trees.unwrap_or(scene.render.trees);
            print!("{}", sylva::app::plan::describe(&scene, &estimate, mode, size, Some(&cache.unwrap_or_else(default_cache_dir))));
        }
        Command::Track { scenario, csv, rate_hz } => {
            let loaded = scenario::load_file(&scenario)?;
            let path = sylva::camera::CameraPath::from_desc(&loaded.flythrough);
            let duration = loaded.flythrough.duration();
            let rows = (duration * rate_hz + 1e-9).floor() as usize + 1;
            if rows > scenario::track::MAX_TRACK_ROWS {
                return Err(anyhow::Error::new(InputError(format!(
                    "{rows} rows at {rate_hz} Hz over {duration} s, more than the {} a track may hold: lower --rate-hz",
                    scenario::track::MAX_TRACK_ROWS
                ))));
            }
            let keys: Vec<_> = (0..rows).map(|k| path.keyframe_at(k as f64 / rate_hz)).collect();
            let geo = sylva::geo::GeoFrame::of_terrain(&loaded.terrain);
            std::fs::write(&csv, scenario::track::write(&keys, geo.as_ref())).with_context(|| csv.display().to_string())?;
            let units = if geo.is_some() { "latitude, longitude and altitude" } else { "world metres" };
            println!("wrote {rows} rows at {rate_hz} Hz ({units}) over {duration} s to {}", csv.display());
        }
        Command::View { scenario, size, trees, time, paused, no_panel, frames, exit_after, screenshot, shaders, no_shader_reload, no_vsync, cache, adapter } => {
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
                start_time_s: time,
                paused,
                hide_panel: no_panel,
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
            // Fail on a bad scenario or output folder before starting the GPU, with exit code 2.
            scenario::load_file(&scenario)?;
            let stem = scenario.file_stem().map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
            let out_dir = out.unwrap_or_else(|| Path::new("out").join(stem));
            writable_dir(&out_dir)?;
            let ctx = gpu::create_headless(adapter.as_deref())?;
            println!("adapter: {} ({}), driver {}", ctx.info.name, ctx.info.backend, ctx.info.driver);
            let opts = sylva::app::watch::WatchOptions {
                out_dir,
                size,
                frame,
                trees,
                exit_after: exit_after.map(std::time::Duration::from_secs_f64),
                cache_dir: Some(cache.unwrap_or_else(default_cache_dir)),
            };
            sylva::app::watch::watch(&ctx, &scenario, &opts)?;
        }
        Command::Check { scenario: path } => {
            // Parsed, validated, its files' headers read and its work estimated: no mesh is
            // generated and no image decoded, so that any scenario is answered at once.
            let (scenario, estimate) = scenario::load_estimated(&path)?;
            println!("{}", scenario.summary());
            if let Some((w, h)) = estimate.heightmap {
                let t = &scenario.terrain;
                let cells = |samples: u32| (samples.max(2) - 1).div_ceil(t.chunk_cells).max(1);
                println!(
                    "  heightmap {w}×{h} samples, {:.1} × {:.1} m apart, {} chunks",
                    t.size_m.0 / f64::from(w.max(2) - 1),
                    t.size_m.1 / f64::from(h.max(2) - 1),
                    cells(w) * cells(h)
                );
            }
            println!("{}", estimate.describe());
            println!("ok");
        }
        Command::Sun { lat, lon, utc } => {
            let p = sylva::sun::solar_position(lat, lon, utc);
            println!("elevation_deg: {:.4}", p.elevation_deg);
            println!("azimuth_deg: {:.4}", p.azimuth_deg);
        }
    }
    Ok(0)
}

/// Exit code of a `fly` stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report it).
const INTERRUPTED_EXIT: u8 = 130;

/// A wrong request that clap cannot see (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// `err` and its causes, joined by ": ", each cause once: an error that already ends with its
/// cause's message (a path and what the operating system said) does not repeat it.
fn error_text(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let message = cause.to_string();
        if text.ends_with(&message) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&message);
    }
    text
}

/// Exit code for an error: input errors 2, no adapter 3, else 1.
fn exit_code(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        let input = cause.is::<ScenarioError>()
            || cause.is::<SceneError>()
            || cause.is::<InputError>()
            || cause.is::<sylva::bench::BenchFileError>()
            || cause.is::<sylva::app::bake::TooManyViews>()
            || cause.is::<sylva::app::live::LoadError>()
            || matches!(cause.downcast_ref(), Some(sylva::app::fly::FlyError::Resume { .. }))
            || matches!(cause.downcast_ref(), Some(sylva::app::watch::WatchFailure::Load(_)))
            || matches!(cause.downcast_ref(), Some(sylva::app::viewer::ViewError::Load(_)));
        if input {
            return 2;
        }
        if cause.is::<GpuError>() || matches!(cause.downcast_ref(), Some(sylva::app::bench::BenchError::NoTimestamps)) || matches!(cause.downcast_ref(), Some(sylva::app::viewer::ViewError::Gpu(_))) {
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
        Ok(code) => ExitCode::from(code),
        Err(err) => {
            eprintln!("error: {}", error_text(&err));
            ExitCode::from(exit_code(&err))
        }
    }
}
