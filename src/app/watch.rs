//! `sylva watch`: the headless watcher. It keeps a scene live and writes a preview frame
//! after every successful reload, so that an author without a window (or a test) sees each
//! edit. Every reload prints one line: what was rebuilt and how long it took, or the error.

use super::fly::{write_png, FlyError};
use super::headless::{HeadlessTarget, COLOR_FORMAT};
use super::live::{LiveScene, LoadError};
use super::watcher::{FileWatcher, WatchError};
use crate::gpu::GpuContext;
use crate::render::Renderer;
use crate::scenario::TreeMode;
use crate::scene::Scene;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How to watch.
#[derive(Debug, Clone)]
pub struct WatchOptions {
    /// Folder of `preview.png` (created if missing).
    pub out_dir: PathBuf,
    /// Preview size [default: the scenario's].
    pub size: Option<(u32, u32)>,
    /// Which frame of the flythrough the preview shows.
    pub frame: u64,
    /// How trees are drawn, overriding the scenario's.
    pub trees: Option<TreeMode>,
    /// Stop after this long (for scripts); `None`: run until killed.
    pub exit_after: Option<Duration>,
    /// Light field cache folder.
    pub cache_dir: Option<PathBuf>,
}

/// Why the watcher stopped.
#[derive(Debug, thiserror::Error)]
pub enum WatchFailure {
    /// The first load failed (later failures keep the last good scene instead).
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The file watcher could not start.
    #[error(transparent)]
    Watch(#[from] WatchError),
    /// The preview could not be written.
    #[error(transparent)]
    Write(#[from] FlyError),
}

/// Renders frame `frame` of `scene` (its forest streamed in whole) as an image of `size`.
pub fn render_preview(ctx: &GpuContext, renderer: &mut Renderer, scene: &Scene, size: (u32, u32), frame: u64) -> image::RgbaImage {
    let target = HeadlessTarget::new(&ctx.device, size);
    let input = scene.frame_input(frame.min(scene.frame_count.saturating_sub(1)));
    renderer.stream_forest_now(scene, &input);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    renderer.render(&ctx.queue, &mut encoder, scene, &input, &target.targets(), None);
    target.copy_to_readback(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    target.read_image(&ctx.device)
}

/// Writes the preview to `dir/preview.png` through a temporary file, so that a reader never
/// sees half a picture.
fn write_preview(dir: &Path, img: &image::RgbaImage) -> Result<PathBuf, FlyError> {
    let path = dir.join("preview.png");
    let partial = dir.join(".preview.png.partial");
    write_png(&partial, img)?;
    std::fs::rename(&partial, &path).map_err(|source| FlyError::Write { path: path.clone(), source })?;
    Ok(path)
}

/// Prints a line to stdout at once (the log a script follows).
fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Runs the watcher on the scenario at `path` until killed (or `exit_after`).
pub fn watch(ctx: &GpuContext, path: &Path, opts: &WatchOptions) -> Result<(), WatchFailure> {
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| FlyError::Write { path: opts.out_dir.clone(), source })?;
    let started = Instant::now();
    // Watch before loading, so that a save during the first load is not missed.
    let mut watcher = FileWatcher::new()?;
    watcher.watch_files(&[path.to_owned()])?;
    let mut live = LiveScene::load(ctx, path, opts.cache_dir.clone())?;
    watcher.watch_files(&live.files())?;
    let mut renderer = Renderer::new(&ctx.device, &ctx.queue, &live.scene, &live.lightfields, COLOR_FORMAT);
    let set_mode = |renderer: &mut Renderer| {
        if let Some(mode) = opts.trees {
            renderer.set_tree_mode(&ctx.device, mode);
        }
    };
    set_mode(&mut renderer);
    let size = |live: &LiveScene| opts.size.unwrap_or(live.scene.render.size);
    let img = render_preview(ctx, &mut renderer, &live.scene, size(&live), opts.frame);
    let preview = write_preview(&opts.out_dir, &img)?;
    say(&format!("watching {} ({} files); preview {} in {:.0} ms", path.display(), live.files().len(), preview.display(), started.elapsed().as_secs_f64() * 1e3));
    let mut reloads = 0u64;
    loop {
        let left = match opts.exit_after {
            Some(limit) => match limit.checked_sub(started.elapsed()) {
                Some(left) => left,
                None => break,
            },
            None => Duration::from_secs(3600),
        };
        let touched = watcher.wait(left.min(Duration::from_secs(1)));
        if touched.is_empty() {
            continue;
        }
        reloads += 1;
        match live.reload(ctx, &mut renderer, &touched) {
            Ok(done) if done.rebuilt.is_empty() => say(&format!("reload {reloads} ok: nothing changed ({:.1} ms)", done.ms)),
            Ok(done) => {
                set_mode(&mut renderer);
                let t = Instant::now();
                let img = render_preview(ctx, &mut renderer, &live.scene, size(&live), opts.frame);
                write_preview(&opts.out_dir, &img)?;
                let frame_ms = t.elapsed().as_secs_f64() * 1e3;
                let latency = super::watcher::since_modified_ms(&touched).map_or_else(String::new, |l| format!("; save to preview {l:.0} ms"));
                say(&format!("reload {reloads} ok: rebuilt {} in {:.1} ms; preview in {frame_ms:.0} ms{latency}", done.rebuilt.join(", "), done.ms));
            }
            Err(e) => say(&format!("reload {reloads} failed, keeping the last good scene: {}", e.describe())),
        }
        // The scenario may now reference other files (or, broken, still the old ones). A folder
        // that cannot be watched is reported, not fatal: the scene keeps its last good state.
        if let Err(e) = watcher.watch_files(&live.files()) {
            say(&format!("warning: {e}"));
        }
    }
    Ok(())
}
