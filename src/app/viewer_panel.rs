//! The viewer's egui panel: frame times against the budget with the GPU time of each pass,
//! trees drawn, the adapter, the tree mode, the camera and sun controls, and the last reload.

use super::free_camera::{CameraMode, ViewerCamera};
use crate::scenario::TreeMode;
use std::collections::VecDeque;
use std::time::Instant;

/// Frames the frame-time graph shows.
const GRAPH_FRAMES: usize = 240;

/// How the last reload went, for the panel.
#[derive(Debug, Clone)]
pub struct ReloadStatus {
    /// What was reloaded: "scenario" or "shaders".
    pub what: &'static str,
    /// Whether it was applied.
    pub ok: bool,
    /// What was rebuilt, or the error (with file:line:col and field).
    pub text: String,
    /// How long it took, milliseconds.
    pub ms: f64,
    /// When it happened.
    pub at: Instant,
}

/// What the panel shows and the user sets in it.
pub struct PanelState {
    /// Wall time of recent frames, milliseconds, oldest first.
    pub frame_ms: VecDeque<f64>,
    /// GPU time of each pass in the last frame, milliseconds.
    pub pass_ms: Vec<(&'static str, f64)>,
    /// The frame budget, milliseconds.
    pub budget_ms: f64,
    /// Trees drawn in the last frame.
    pub trees_drawn: u64,
    /// The adapter, in words.
    pub adapter: String,
    /// The scenario's name.
    pub scenario: String,
    /// How trees are drawn.
    pub tree_mode: TreeMode,
    /// Whether the scene has trees at all (else the mode switch is hidden).
    pub draws_trees: bool,
    /// The sun slider: clock shift, seconds (see `SunPath::at_shifted`).
    pub sun_shift_s: f64,
    /// How far the slider reaches each way, seconds.
    pub sun_range_s: f64,
    /// The sun now: elevation and azimuth, degrees.
    pub sun_deg: (f64, f64),
    /// The last reload, if any.
    pub last_reload: Option<ReloadStatus>,
}

impl PanelState {
    /// Records a frame's wall time.
    pub fn push_frame(&mut self, ms: f64) {
        if self.frame_ms.len() == GRAPH_FRAMES {
            self.frame_ms.pop_front();
        }
        self.frame_ms.push_back(ms);
    }
}

/// What the user asked for in the panel this frame (the rest it changes in place).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PanelActions {
    /// A new tree mode was picked.
    pub tree_mode: Option<TreeMode>,
    /// Switch between following the flythrough and free flight.
    pub toggle_camera: bool,
}

/// Draws the panel into `ui`; the flythrough lasts `duration_s`.
pub fn show(ui: &mut egui::Ui, state: &mut PanelState, camera: &mut ViewerCamera, duration_s: f64) -> PanelActions {
    let mut actions = PanelActions::default();
    ui.heading(format!("sylva: {}", state.scenario));
    ui.label(format!("adapter: {}", state.adapter));
    // First, so that a failed save is seen at once.
    reload_status(ui, state.last_reload.as_ref());
    ui.separator();
    frame_times(ui, state);
    ui.separator();
    ui.label(format!("trees drawn: {}", state.trees_drawn));
    if state.draws_trees {
        ui.horizontal_wrapped(|ui| {
            ui.label("trees:");
            for mode in [TreeMode::Geometry, TreeMode::Billboard, TreeMode::Iterative, TreeMode::Raycast, TreeMode::Hybrid] {
                if ui.selectable_label(state.tree_mode == mode, mode.name()).clicked() && state.tree_mode != mode {
                    actions.tree_mode = Some(mode);
                }
            }
        });
    }
    ui.separator();
    ui.horizontal(|ui| {
        let follow = camera.mode == CameraMode::Follow;
        if ui.selectable_label(follow, "follow flythrough").clicked() && !follow {
            actions.toggle_camera = true;
        }
        if ui.selectable_label(!follow, "free flight").clicked() && follow {
            actions.toggle_camera = true;
        }
    });
    ui.horizontal(|ui| {
        if ui.button(if camera.playing { "pause" } else { "play" }).clicked() {
            camera.playing = !camera.playing;
        }
        ui.add_enabled(duration_s > 0.0, egui::Slider::new(&mut camera.time_s, 0.0..=duration_s.max(0.0)).fixed_decimals(2).text("s"));
    });
    if camera.mode == CameraMode::Free {
        ui.add(egui::Slider::new(&mut camera.speed_m_s, 1.0..=2000.0).logarithmic(true).text("m/s"));
        ui.small("W A S D: fly, Q E: down/up, Shift: fast, right mouse button: look");
    }
    ui.small("F: follow/free, Space: play/pause, Tab: hide this panel, Esc: quit");
    ui.separator();
    // Hours for a geographic sun's half-day reach, seconds for short keyframe spans.
    let (unit, per) = if state.sun_range_s >= 3600.0 { ("h", 3600.0) } else { ("s", 1.0) };
    let range = state.sun_range_s / per;
    let mut shift = state.sun_shift_s / per;
    let slider = egui::Slider::new(&mut shift, -range..=range).fixed_decimals(2).text(format!("sun clock shift, {unit}"));
    if ui.add_enabled(range > 0.0, slider).changed() {
        state.sun_shift_s = shift * per;
    }
    ui.label(format!("sun: elevation {:.1}°, azimuth {:.1}°", state.sun_deg.0, state.sun_deg.1));
    actions
}

/// The frame-time graph over the last frames, with the budget line, and the last frame's
/// GPU time per pass.
fn frame_times(ui: &mut egui::Ui, state: &PanelState) {
    let last = state.frame_ms.back().copied().unwrap_or(0.0);
    ui.label(format!("frame {last:.1} ms ({:.0} fps), budget {:.2} ms", 1000.0 / last.max(1e-3), state.budget_ms));
    let width = ui.available_width();
    let (response, painter) = ui.allocate_painter(egui::vec2(width, 90.0), egui::Sense::hover());
    let rect = response.rect;
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
    // The scale holds the budget line and all but the rarest spikes (those are clipped), so
    // that one slow frame, such as the first, does not flatten the rest.
    let mut sorted: Vec<f64> = state.frame_ms.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    let typical = if sorted.is_empty() { 0.0 } else { crate::budget::percentile(&sorted, 95.0) };
    let top = (1.25 * typical).max(2.0 * state.budget_ms);
    let y = |ms: f64| rect.bottom() - (ms.min(top) / top) as f32 * rect.height();
    let budget_y = y(state.budget_ms);
    painter.line_segment([egui::pos2(rect.left(), budget_y), egui::pos2(rect.right(), budget_y)], egui::Stroke::new(1.0, egui::Color32::from_rgb(220, 80, 60)));
    painter.text(egui::pos2(rect.left() + 2.0, budget_y - 2.0), egui::Align2::LEFT_BOTTOM, format!("{:.2} ms", state.budget_ms), egui::FontId::monospace(10.0), egui::Color32::from_rgb(220, 80, 60));
    let dx = rect.width() / GRAPH_FRAMES as f32;
    let points: Vec<egui::Pos2> = state.frame_ms.iter().enumerate().map(|(i, &ms)| egui::pos2(rect.left() + i as f32 * dx, y(ms))).collect();
    painter.add(egui::Shape::line(points, egui::Stroke::new(1.5, egui::Color32::from_rgb(120, 200, 120))));
    painter.text(egui::pos2(rect.right() - 2.0, rect.top() + 2.0), egui::Align2::RIGHT_TOP, format!("{top:.0} ms"), egui::FontId::monospace(10.0), egui::Color32::GRAY);
    if state.pass_ms.is_empty() {
        ui.small("GPU pass times: the adapter has no timestamp queries");
    } else {
        let gpu: f64 = state.pass_ms.iter().map(|(_, ms)| ms).sum();
        ui.label(format!("GPU {gpu:.1} ms:"));
        for (name, ms) in &state.pass_ms {
            ui.monospace(format!("  {name:<11}{ms:>8.2} ms"));
        }
    }
}

fn reload_status(ui: &mut egui::Ui, status: Option<&ReloadStatus>) {
    let Some(s) = status else {
        ui.label("no reload yet: save the scenario, a file it uses, or a shader");
        return;
    };
    let ago = s.at.elapsed().as_secs_f64();
    let (colour, verdict) = if s.ok { (egui::Color32::from_rgb(120, 200, 120), "applied") } else { (egui::Color32::from_rgb(230, 90, 70), "failed, the last good one stays") };
    ui.colored_label(colour, format!("{} reload {verdict} ({:.1} ms, {ago:.0} s ago)", s.what, s.ms));
    ui.add(egui::Label::new(egui::RichText::new(&s.text).monospace().color(colour)).wrap());
}
