//! `sylva view`: the interactive viewer. A window shows the live scene, flown freely or along
//! its flythrough, with the egui panel; saving the scenario, a file it references or a shader
//! reloads it while the camera, time and panel settings stay as the user left them.

use super::free_camera::{CameraMode, FlyInput, ViewerCamera};
use super::live::{LiveScene, LoadError};
use super::viewer_panel::{self, PanelState, ReloadStatus};
use super::watcher::{FileWatcher, WatchError};
use super::window::WindowGpu;
use crate::budget::{percentile, GpuTimer};
use crate::gpu::GpuError;
use crate::render::{FrameInput, RenderTargets, Renderer, ShaderSet};
use crate::scenario::TreeMode;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::WindowId;

/// How to run the viewer.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Window size, pixels [default: the scenario's].
    pub size: Option<(u32, u32)>,
    /// How trees are drawn, overriding the scenario's.
    pub trees: Option<TreeMode>,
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
    #[error("cannot open a window: {0}")]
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

/// Everything alive while the window is open.
struct Running {
    gpu: WindowGpu,
    live: LiveScene,
    renderer: Renderer,
    watcher: FileWatcher,
    timer: Option<GpuTimer>,
    camera: ViewerCamera,
    panel: PanelState,
    /// The tree mode the user picked, kept across reloads.
    tree_mode: Option<TreeMode>,
    keys: HashSet<KeyCode>,
    /// Right mouse button held: the mouse looks around.
    looking: bool,
    cursor: Option<(f64, f64)>,
    look: (f64, f64),
    last_frame: Instant,
    frame_ms: Vec<f64>,
    trees_total: u64,
}

struct Viewer {
    scenario: PathBuf,
    opts: ViewOptions,
    running: Option<Running>,
    started: Instant,
    result: Result<Option<ViewSummary>, ViewError>,
}

/// Opens the viewer on the scenario at `path` and runs it until the window closes (or
/// `frames`/`exit_after`); returns what it measured.
pub fn view(path: &Path, opts: ViewOptions) -> Result<ViewSummary, ViewError> {
    let event_loop = EventLoop::new().map_err(|e| ViewError::Window(e.to_string()))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut viewer = Viewer { scenario: path.to_owned(), opts, running: None, started: Instant::now(), result: Ok(None) };
    event_loop.run_app(&mut viewer).map_err(|e| ViewError::Window(e.to_string()))?;
    match viewer.result {
        Ok(Some(summary)) => Ok(summary),
        Ok(None) => Err(ViewError::Window("the window closed before the first frame".into())),
        Err(e) => Err(e),
    }
}

impl Viewer {
    fn start(&mut self, event_loop: &ActiveEventLoop) -> Result<Running, ViewError> {
        // The watcher reports absolute paths.
        self.opts.shader_dir = self.opts.shader_dir.as_deref().map(|d| std::path::absolute(d).unwrap_or_else(|_| d.to_owned()));
        let size = match self.opts.size {
            Some(s) => s,
            None => crate::scenario::load_file(&self.scenario).map_err(LoadError::from)?.render.size,
        };
        let attributes = winit::window::Window::default_attributes()
            .with_title(format!("sylva: {}", self.scenario.display()))
            .with_inner_size(winit::dpi::PhysicalSize::new(size.0, size.1));
        let window = Arc::new(event_loop.create_window(attributes).map_err(|e| ViewError::Window(e.to_string()))?);
        let gpu = WindowGpu::new(window, self.opts.adapter.as_deref(), self.opts.vsync)?;
        let adapter = format!("{} ({})", gpu.ctx.info.name, gpu.ctx.info.backend);
        println!("adapter: {adapter}, driver {}", gpu.ctx.info.driver);
        // Watch before loading, so that a save during the first load is not missed.
        let mut watcher = FileWatcher::new()?;
        watcher.watch_files(std::slice::from_ref(&self.scenario))?;
        let live = LiveScene::load(&gpu.ctx, &self.scenario, self.opts.cache_dir.clone())?;
        watcher.watch_files(&live.files())?;
        let mut renderer = Renderer::new(&gpu.ctx.device, &gpu.ctx.queue, &live.scene, &live.lightfields, gpu.format());
        if let Some(dir) = &self.opts.shader_dir {
            watcher.watch_dir(dir)?;
            // Start from the folder's shaders, so that what is edited is what is drawn.
            if let Err(e) = ShaderSet::load_dir(dir).map_err(|e| e.to_string()).and_then(|s| renderer.reload_shaders(&gpu.ctx.device, s)) {
                tracing::warn!("shaders in {}: {e}; drawing with the built-in ones", dir.display());
            }
        }
        if let Some(mode) = self.opts.trees {
            renderer.set_tree_mode(&gpu.ctx.device, mode);
        }
        let scene = &live.scene;
        let panel = PanelState {
            frame_ms: Default::default(),
            pass_ms: Vec::new(),
            budget_ms: scene.render.budget_ms,
            trees_drawn: 0,
            adapter,
            scenario: scene.name.clone(),
            tree_mode: renderer.tree_mode(),
            draws_trees: scene.draws_trees(),
            sun_shift_s: 0.0,
            sun_range_s: scene.sun.shift_range_s(),
            sun_deg: (0.0, 0.0),
            last_reload: None,
        };
        let timer = GpuTimer::new(&gpu.ctx.device, &gpu.ctx.queue);
        Ok(Running {
            camera: ViewerCamera::new(scene.camera.at(0.0)),
            gpu,
            renderer,
            watcher,
            timer,
            panel,
            tree_mode: self.opts.trees,
            keys: HashSet::new(),
            looking: false,
            cursor: None,
            look: (0.0, 0.0),
            last_frame: Instant::now(),
            frame_ms: Vec::new(),
            trees_total: 0,
            live,
        })
    }

}

impl Running {
    /// Applies saved files: the scenario and its references, or the shaders.
    fn reload(&mut self, shader_dir: Option<&Path>) {
        let touched = self.watcher.poll();
        if touched.is_empty() {
            return;
        }
        let start = Instant::now();
        let (shader_files, scene_files): (Vec<PathBuf>, Vec<PathBuf>) =
            touched.into_iter().partition(|t| shader_dir.is_some_and(|d| t.parent() == Some(d)));
        if let Some(dir) = shader_dir.filter(|_| !shader_files.is_empty()) {
            let result = ShaderSet::load_dir(dir).map_err(|e| e.to_string()).and_then(|s| self.renderer.reload_shaders(&self.gpu.ctx.device, s));
            let (ok, text) = match result {
                Ok(()) => (true, "every pipeline rebuilt".to_owned()),
                Err(e) => (false, e),
            };
            self.report(ReloadStatus { what: "shaders", ok, text, ms: start.elapsed().as_secs_f64() * 1e3, at: Instant::now() });
        }
        if scene_files.is_empty() {
            return;
        }
        let status = match self.live.reload(&self.gpu.ctx, &mut self.renderer, &scene_files) {
            Ok(done) => {
                if let Some(mode) = self.tree_mode {
                    self.renderer.set_tree_mode(&self.gpu.ctx.device, mode);
                }
                let scene = &self.live.scene;
                self.panel.draws_trees = scene.draws_trees();
                self.panel.budget_ms = scene.render.budget_ms;
                self.panel.sun_range_s = scene.sun.shift_range_s();
                self.panel.sun_shift_s = self.panel.sun_shift_s.clamp(-self.panel.sun_range_s, self.panel.sun_range_s);
                self.panel.scenario = scene.name.clone();
                let text = if done.rebuilt.is_empty() { "nothing changed".to_owned() } else { format!("rebuilt {}", done.rebuilt.join(", ")) };
                ReloadStatus { what: "scenario", ok: true, text, ms: done.ms, at: Instant::now() }
            }
            Err(e) => ReloadStatus { what: "scenario", ok: false, text: e.describe(), ms: start.elapsed().as_secs_f64() * 1e3, at: Instant::now() },
        };
        self.report(status);
        if let Err(e) = self.watcher.watch_files(&self.live.files()) {
            tracing::warn!("{e}");
        }
    }

    fn report(&mut self, status: ReloadStatus) {
        let verdict = if status.ok { "ok" } else { "failed, keeping the last good one" };
        println!("{} reload {verdict}: {} ({:.1} ms)", status.what, status.text, status.ms);
        self.panel.last_reload = Some(status);
    }

    fn fly_input(&mut self) -> FlyInput {
        let key = |k| if self.keys.contains(&k) { 1.0 } else { 0.0 };
        let input = FlyInput {
            forward: key(KeyCode::KeyW) - key(KeyCode::KeyS),
            right: key(KeyCode::KeyD) - key(KeyCode::KeyA),
            up: key(KeyCode::KeyE) - key(KeyCode::KeyQ),
            look: self.look,
            fast: self.keys.contains(&KeyCode::ShiftLeft) || self.keys.contains(&KeyCode::ShiftRight),
        };
        self.look = (0.0, 0.0);
        input
    }

    /// Draws one frame; returns the copy of it when `keep` asks for a screenshot.
    fn frame(&mut self, shader_dir: Option<&Path>, keep: bool) -> Option<image::RgbaImage> {
        self.reload(shader_dir);
        let now = Instant::now();
        let dt = now.duration_since(self.last_frame).as_secs_f64();
        self.last_frame = now;
        let input = self.fly_input();
        let scene = &self.live.scene;
        let duration = scene.sim_time(scene.frame_count.saturating_sub(1));
        self.camera.update(dt, duration, &input, &scene.terrain.heightmap);
        let t = self.camera.time_s;
        let sun = scene.sun.at_shifted(t, self.panel.sun_shift_s);
        self.panel.sun_deg = (sun.elevation_deg, sun.azimuth_deg);
        let frame_input = FrameInput { camera: self.camera.pose(scene.camera.at(t)), fov_y_deg: scene.render.fov_y_deg, sim_time_s: t, sun };
        let frame = self.gpu.begin_frame()?;
        let (device, queue) = (&self.gpu.ctx.device, &self.gpu.ctx.queue);
        let mut encoder = device.create_command_encoder(&Default::default());
        if let Some(t) = self.timer.as_mut() {
            t.begin_frame();
        }
        let targets = RenderTargets { color: &frame.color, depth: self.gpu.depth(), size: self.gpu.size() };
        let stats = self.renderer.render(queue, &mut encoder, &self.live.scene, &frame_input, &targets, self.timer.as_mut());
        if let Some(t) = self.timer.as_ref() {
            t.resolve(&mut encoder);
        }
        self.panel.trees_drawn = stats.trees_drawn;
        self.panel.tree_mode = self.renderer.tree_mode();
        let mut actions = Default::default();
        let (panel, camera) = (&mut self.panel, &mut self.camera);
        self.gpu.paint_ui(&mut encoder, &frame, |ui| {
            egui::Panel::left("sylva").default_size(300.0).show(ui, |ui| actions = viewer_panel::show(ui, panel, camera, duration));
        });
        let copy = if keep { self.gpu.copy_frame(&mut encoder, &frame) } else { None };
        self.gpu.ctx.queue.submit([encoder.finish()]);
        let shot = copy.map(|(buffer, row)| self.gpu.read_copy(&buffer, row));
        self.gpu.present(frame);
        if let Some(t) = self.timer.as_ref() {
            self.panel.pass_ms = t.read(&self.gpu.ctx.device);
        }
        if let Some(mode) = actions.tree_mode {
            self.renderer.set_tree_mode(&self.gpu.ctx.device, mode);
            self.tree_mode = Some(mode);
        }
        if actions.toggle_camera {
            self.camera.toggle_mode(self.live.scene.camera.at(self.camera.time_s));
        }
        let ms = dt * 1e3;
        self.panel.push_frame(ms);
        self.frame_ms.push(ms);
        self.trees_total += stats.trees_drawn;
        shot
    }

    fn summary(&self) -> ViewSummary {
        // The first interval includes start-up and shader compilation.
        let mut times: Vec<f64> = self.frame_ms.iter().skip(1).copied().collect();
        times.sort_by(f64::total_cmp);
        let frames = self.frame_ms.len() as u64;
        ViewSummary {
            frames,
            size: self.gpu.size(),
            p50_ms: percentile(&times, 50.0),
            p95_ms: percentile(&times, 95.0),
            trees_mean: self.trees_total as f64 / frames.max(1) as f64,
            adapter: self.panel.adapter.clone(),
        }
    }

    fn key(&mut self, code: KeyCode, pressed: bool, event_loop: &ActiveEventLoop) {
        if pressed {
            self.keys.insert(code);
        } else {
            self.keys.remove(&code);
        }
        if !pressed {
            return;
        }
        match code {
            KeyCode::Space => self.camera.playing = !self.camera.playing,
            KeyCode::KeyF => self.camera.toggle_mode(self.live.scene.camera.at(self.camera.time_s)),
            KeyCode::Escape => event_loop.exit(),
            _ => {}
        }
    }
}

impl ApplicationHandler for Viewer {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() {
            return;
        }
        match self.start(event_loop) {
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
