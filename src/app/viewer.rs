//! `sylva view`: the interactive viewer. A window shows the live scene, flown freely or along
//! its flythrough, with the egui panel; saving the scenario, a file it references or a shader
//! reloads it while the camera, time and panel settings stay as the user left them.

use super::free_camera::CameraMode;
use super::live::LoadError;
use super::viewer_session::Session;
use super::watcher::WatchError;
use crate::gpu::GpuError;
use crate::scenario::TreeMode;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::PhysicalKey;
use winit::window::WindowId;

/// How to run the viewer.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Window size, pixels [default: the scenario's].
    pub size: Option<(u32, u32)>,
    /// How trees are drawn, overriding the scenario's.
    pub trees: Option<TreeMode>,
    /// Flythrough time to start at, seconds.
    pub start_time_s: f64,
    /// Start with the flythrough paused.
    pub paused: bool,
    /// Start with the panel hidden (Tab shows it).
    pub hide_panel: bool,
    /// Quit after this many frames.
    pub frames: Option<u64>,
    /// Quit after this long.
    pub exit_after: Option<Duration>,
    /// Write the last frame (panel included) here on quitting.
    pub screenshot: Option<PathBuf>,
    /// A copy of sylva's `shaders/` folder to hot-reload shaders from.
    pub shader_dir: Option<PathBuf>,
    /// GPU adapter, as for `fly`.
    pub adapter: Option<String>,
    /// Wait for the display between frames.
    pub vsync: bool,
    /// Light field cache folder.
    pub cache_dir: Option<PathBuf>,
}

/// Why the viewer stopped early.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// No window could be opened.
    #[error("cannot open a window: {0} (`sylva view` needs an X11 display; `sylva watch` previews headless)")]
    Window(String),
    /// No adapter can draw into the window.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// The scenario failed its first load.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The file watcher could not start.
    #[error(transparent)]
    Watch(#[from] WatchError),
    /// The screenshot could not be written.
    #[error("{path}: {message}", path = .path.display())]
    Screenshot {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// What the viewer measured, printed on quitting.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSummary {
    /// Frames drawn.
    pub frames: u64,
    /// Window size, pixels.
    pub size: (u32, u32),
    /// Frame times, milliseconds: median and 95th percentile (the first frame, which compiles
    /// shaders, left out).
    pub p50_ms: f64,
    /// See `p50_ms`.
    pub p95_ms: f64,
    /// Mean trees drawn per frame.
    pub trees_mean: f64,
    /// The adapter, in words.
    pub adapter: String,
}

impl std::fmt::Display for ViewSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "viewer: {} frames at {}×{} on {}: frame time p50 {:.1} ms ({:.1} fps), p95 {:.1} ms; {:.0} trees drawn a frame",
            self.frames,
            self.size.0,
            self.size.1,
            self.adapter,
            self.p50_ms,
            1000.0 / self.p50_ms.max(1e-6),
            self.p95_ms,
            self.trees_mean
        )
    }
}

struct Viewer {
    scenario: PathBuf,
    opts: ViewOptions,
    running: Option<Session>,
    started: Instant,
    result: Result<Option<ViewSummary>, ViewError>,
}

/// Opens the viewer on the scenario at `path` and runs it until the window closes (or
/// `frames`/`exit_after`); returns what it measured.
pub fn view(path: &Path, opts: ViewOptions) -> Result<ViewSummary, ViewError> {
    let event_loop = EventLoop::new().map_err(|e| ViewError::Window(e.to_string()))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut opts = opts;
    // The watcher reports absolute paths.
    opts.shader_dir = opts.shader_dir.map(|d| std::path::absolute(&d).unwrap_or(d));
    let mut viewer = Viewer { scenario: path.to_owned(), opts, running: None, started: Instant::now(), result: Ok(None) };
    event_loop.run_app(&mut viewer).map_err(|e| ViewError::Window(e.to_string()))?;
    match viewer.result {
        Ok(Some(summary)) => Ok(summary),
        Ok(None) => Err(ViewError::Window("the window closed before the first frame".into())),
        Err(e) => Err(e),
    }
}

impl ApplicationHandler for Viewer {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() {
            return;
        }
        match Session::start(&self.scenario, &self.opts, event_loop) {
            Ok(running) => {
                running.gpu.window.request_redraw();
                self.running = Some(running);
            }
            Err(e) => {
                self.result = Err(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(running) = self.running.as_mut() else {
            return;
        };
        let used_by_ui = running.gpu.egui_event(&event);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => running.gpu.resize(size.width, size.height),
            WindowEvent::KeyboardInput { event, .. } if !used_by_ui || event.state == ElementState::Released => {
                if let PhysicalKey::Code(code) = event.physical_key {
                    running.key(code, event.state == ElementState::Pressed, event_loop);
                }
            }
            WindowEvent::MouseInput { button: MouseButton::Right, state, .. } => {
                running.looking = state == ElementState::Pressed && !used_by_ui && running.camera.mode == CameraMode::Free;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (running.looking, running.cursor) {
                    running.look.0 += position.x - x;
                    running.look.1 += position.y - y;
                }
                running.cursor = Some((position.x, position.y));
            }
            WindowEvent::RedrawRequested => {
                let before = running.frame_ms.len() as u64;
                let last = self.opts.frames.is_some_and(|n| before + 1 >= n) || self.opts.exit_after.is_some_and(|d| self.started.elapsed() >= d);
                let shot = running.frame(self.opts.shader_dir.as_deref(), last && self.opts.screenshot.is_some());
                if running.frame_ms.len() as u64 == before || !last {
                    return;
                }
                if let Some(path) = &self.opts.screenshot {
                    match shot.map(|img| img.save(path)) {
                        Some(Ok(())) => println!("screenshot: {}", path.display()),
                        Some(Err(e)) => self.result = Err(ViewError::Screenshot { path: path.clone(), message: e.to_string() }),
                        None => tracing::warn!("the window's surface does not allow copies: no screenshot"),
                    }
                }
                event_loop.exit();
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(running) = &self.running {
            running.gpu.window.request_redraw();
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        if let (Some(running), Ok(None)) = (&self.running, &self.result) {
            self.result = Ok(Some(running.summary()));
        }
    }
}
