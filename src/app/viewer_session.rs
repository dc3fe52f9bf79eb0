//! One viewing session: the window's device, the live scene and its renderer, the file
//! watcher, the camera and the panel, and what one frame does with them (apply saved files,
//! move the camera, draw the scene and the panel, time it).

use super::free_camera::{CameraMode, FlyInput, ViewerCamera};
use super::live::{LiveScene, LoadError};
use super::viewer::{ViewError, ViewOptions, ViewSummary};
use super::viewer_panel::{self, PanelState, ReloadStatus};
use super::watcher::FileWatcher;
use super::window::WindowGpu;
use crate::budget::{percentile, GpuTimer};
use crate::render::{FrameInput, RenderTargets, Renderer, ShaderSet};
use crate::scenario::TreeMode;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use winit::event_loop::ActiveEventLoop;
use winit::keyboard::KeyCode;

/// Everything alive while the window is open.
pub(super) struct Session {
    pub(super) gpu: WindowGpu,
    pub(super) live: LiveScene,
    pub(super) renderer: Renderer,
    pub(super) watcher: FileWatcher,
    pub(super) timer: Option<GpuTimer>,
    pub(super) camera: ViewerCamera,
    pub(super) panel: PanelState,
    /// The tree mode the user picked, kept across reloads.
    pub(super) tree_mode: Option<TreeMode>,
    pub(super) keys: HashSet<KeyCode>,
    /// Right mouse button held: the mouse looks around.
    pub(super) looking: bool,
    pub(super) cursor: Option<(f64, f64)>,
    pub(super) look: (f64, f64),
    pub(super) last_frame: Instant,
    pub(super) frame_ms: Vec<f64>,
    pub(super) trees_total: u64,
    /// Whether the panel is shown (Tab hides it, to see the whole frame).
    pub(super) show_panel: bool,
    /// The panel's width in the last frame, pixels: the view starts right of it.
    pub(super) panel_px: u32,
    /// Files of the reload applied this frame, to time the save to the frame that shows it.
    pub(super) reloaded: Vec<PathBuf>,
}

impl Session {
    /// Opens the window and the device, loads the scene and starts watching its files.
    pub(super) fn start(scenario: &Path, opts: &ViewOptions, event_loop: &ActiveEventLoop) -> Result<Session, ViewError> {
        let size = match opts.size {
            Some(s) => s,
            None => crate::scenario::load_file(scenario).map_err(LoadError::from)?.render.size,
        };
        let attributes = winit::window::Window::default_attributes()
            .with_title(format!("sylva: {}", scenario.display()))
            .with_inner_size(winit::dpi::PhysicalSize::new(size.0, size.1));
        let window = Arc::new(event_loop.create_window(attributes).map_err(|e| ViewError::Window(e.to_string()))?);
        let gpu = WindowGpu::new(window, opts.adapter.as_deref(), opts.vsync)?;
        let adapter = format!("{} ({})", gpu.ctx.info.name, gpu.ctx.info.backend);
        println!("adapter: {adapter}, driver {}", gpu.ctx.info.driver);
        // Watch before loading, so that a save during the first load is not missed.
        let mut watcher = FileWatcher::new()?;
        watcher.watch_files(&[scenario.to_owned()])?;
        let live = LiveScene::load(&gpu.ctx, scenario, opts.cache_dir.clone())?;
        watcher.watch_files(&live.files())?;
        let mut renderer = Renderer::new(&gpu.ctx.device, &gpu.ctx.queue, &live.scene, &live.lightfields, gpu.format());
        if let Some(dir) = &opts.shader_dir {
            watcher.watch_dir(dir)?;
            // Start from the folder's shaders, so that what is edited is what is drawn.
            if let Err(e) = load_shaders(&mut renderer, &gpu.ctx.device, dir) {
                tracing::warn!("shaders in {}: {e}; drawing with the built-in ones", dir.display());
            }
        }
        if let Some(mode) = opts.trees {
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
        Ok(Session {
            camera: ViewerCamera { time_s: opts.start_time_s, playing: !opts.paused, ..ViewerCamera::new(scene.camera.at(opts.start_time_s)) },
            gpu,
            renderer,
            watcher,
            timer,
            panel,
            tree_mode: opts.trees,
            keys: HashSet::new(),
            looking: false,
            cursor: None,
            look: (0.0, 0.0),
            last_frame: Instant::now(),
            frame_ms: Vec::new(),
            trees_total: 0,
            reloaded: Vec::new(),
            show_panel: !opts.hide_panel,
            panel_px: 0,
            live,
        })
    }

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
            let result = load_shaders(&mut self.renderer, &self.gpu.ctx.device, dir);
            let (ok, text) = match result {
                Ok(()) => (true, "every pipeline rebuilt".to_owned()),
                Err(e) => (false, e),
            };
            if ok {
                self.reloaded.extend(shader_files);
            }
            self.report(ReloadStatus { what: "shaders", ok, text, ms: start.elapsed().as_secs_f64() * 1e3, at: Instant::now() });
        }
        if scene_files.is_empty() {
            return;
        }
        let status = match self.live.reload(&self.gpu.ctx, &mut self.renderer, &scene_files) {
            Ok(done) => {
                self.reloaded.extend(scene_files);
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
        let ok = status.ok;
        self.report(status);
        if ok {
            println!("kept: {}", self.kept());
        }
        if let Err(e) = self.watcher.watch_files(&self.live.files()) {
            tracing::warn!("{e}");
        }
    }

    /// What the user set that a reload leaves alone, in words (logged after each reload).
    fn kept(&self) -> String {
        let c = &self.camera;
        let p = c.pose(self.live.scene.camera.at(c.time_s));
        format!(
            "{} camera at ({:.1}, {:.1}, {:.1}) heading {:.1}°, time {:.2} s {}, trees {}, sun shift {:.0} s",
            if c.mode == CameraMode::Free { "free" } else { "flythrough" },
            p.position.x,
            p.position.y,
            p.position.z,
            p.heading_deg,
            c.time_s,
            if c.playing { "playing" } else { "paused" },
            self.renderer.tree_mode().name(),
            self.panel.sun_shift_s
        )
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
    pub(super) fn frame(&mut self, shader_dir: Option<&Path>, keep: bool) -> Option<image::RgbaImage> {
        self.reload(shader_dir);
        let now = Instant::now();
        let dt = now.duration_since(self.last_frame).as_secs_f64();
        self.last_frame = now;
        let input = self.fly_input();
        let scene = &self.live.scene;
        let duration = scene.sim_time(scene.frame_count.saturating_sub(1));
        self.camera.update(dt, duration, &input, &scene.terrain.heightmap);
        let t = self.camera.time_s;
        let camera = self.camera.pose(scene.camera.at(t));
        let sun = scene.sun.at_shifted(t, camera.position, self.panel.sun_shift_s);
        self.panel.sun_deg = (sun.elevation_deg, sun.azimuth_deg);
        let frame_input = FrameInput { camera, fov_y_deg: scene.render.fov_y_deg, sim_time_s: t, sun };
        let frame = self.gpu.begin_frame()?;
        let (device, queue) = (&self.gpu.ctx.device, &self.gpu.ctx.queue);
        let mut encoder = device.create_command_encoder(&Default::default());
        if let Some(t) = self.timer.as_mut() {
            t.begin_frame();
        }
        // The view takes the window right of the panel (as wide as last frame's panel).
        let (w, h) = self.gpu.size();
        let viewport = (self.show_panel && self.panel_px > 0 && self.panel_px + 64 < w).then(|| [self.panel_px, 0, w - self.panel_px, h]);
        let targets = RenderTargets { color: &frame.color, depth: self.gpu.depth(), size: (w, h), viewport };
        let stats = self.renderer.render(queue, &mut encoder, &self.live.scene, &frame_input, &targets, self.timer.as_mut());
        if let Some(t) = self.timer.as_ref() {
            t.resolve(&mut encoder);
        }
        self.panel.trees_drawn = stats.trees_drawn;
        self.panel.tree_mode = self.renderer.tree_mode();
        let mut actions = Default::default();
        let (panel, camera, show) = (&mut self.panel, &mut self.camera, self.show_panel);
        let mut panel_right = 0.0;
        self.gpu.paint_ui(&mut encoder, &frame, |ui| {
            if show {
                let shown = egui::Panel::left("sylva").default_size(300.0).show(ui, |ui| {
                    egui::ScrollArea::vertical().show(ui, |ui| actions = viewer_panel::show(ui, panel, camera, duration));
                });
                panel_right = shown.response.rect.right();
            }
        });
        self.panel_px = (panel_right * self.gpu.egui.pixels_per_point()).ceil() as u32;
        let copy = if keep { self.gpu.copy_frame(&mut encoder, &frame) } else { None };
        self.gpu.ctx.queue.submit([encoder.finish()]);
        let shot = copy.map(|(buffer, row)| self.gpu.read_copy(&buffer, row));
        self.gpu.present(frame);
        if !self.reloaded.is_empty() {
            let _ = self.gpu.ctx.device.poll(wgpu::PollType::wait_indefinitely());
            if let Some(ms) = super::watcher::since_modified_ms(&std::mem::take(&mut self.reloaded)) {
                println!("reload shown: save to frame {ms:.0} ms");
                if let Some(status) = self.panel.last_reload.as_mut() {
                    status.text += &format!("; save to frame {ms:.0} ms");
                }
            }
        }
        // The GPU times arrive a frame or two later: reading them back never stalls the frame.
        if let Some(t) = self.timer.as_mut() {
            t.read_later(&self.gpu.ctx.device, &self.gpu.ctx.queue);
            if let Some(times) = t.poll(&self.gpu.ctx.device) {
                self.panel.pass_ms = times;
            }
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

    pub(super) fn summary(&self) -> ViewSummary {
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

    pub(super) fn key(&mut self, code: KeyCode, pressed: bool, event_loop: &ActiveEventLoop) {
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
            KeyCode::Tab => self.show_panel = !self.show_panel,
            KeyCode::Escape => event_loop.exit(),
            _ => {}
        }
    }
}

/// Reads the shaders in `dir` and builds `renderer`'s pipelines from them; on any error (a
/// missing file, failed validation) the old pipelines stay.
fn load_shaders(renderer: &mut Renderer, device: &wgpu::Device, dir: &Path) -> Result<(), String> {
    ShaderSet::load_dir(dir).map_err(|e| e.to_string()).and_then(|s| renderer.reload_shaders(device, s))
}
