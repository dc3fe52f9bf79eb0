//! The viewer's camera: free flight from keyboard and mouse, or following the scenario's
//! flythrough with play, pause and scrub. CPU-pure, so that the controls are tested without a
//! window.

use crate::camera::CameraPose;
use crate::terrain::Heightmap;
use glam::DVec3;

/// The keys and mouse motion of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlyInput {
    /// Forward (+1, W) or back (−1, S).
    pub forward: f64,
    /// Right (+1, D) or left (−1, A).
    pub right: f64,
    /// Up (+1, E) or down (−1, Q), along the world's vertical.
    pub up: f64,
    /// Mouse motion while looking, pixels (x right, y down).
    pub look: (f64, f64),
    /// Whether the fast key (Shift) is held.
    pub fast: bool,
}

/// Degrees of turn per pixel of mouse motion.
const DEGREES_PER_PIXEL: f64 = 0.15;
/// Pitch stays inside ±89°, short of straight up or down, where heading is undefined.
const MAX_PITCH_DEG: f64 = 89.0;
/// How much faster the fast key flies.
const FAST: f64 = 5.0;
/// The free camera keeps this far above the ground, metres.
const MIN_CLEARANCE_M: f64 = 1.0;

/// Where the viewer's camera comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMode {
    /// The scenario's flythrough at the viewer's time.
    Follow,
    /// Flown by the user.
    Free,
}

/// The viewer's camera state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewerCamera {
    /// Follow or free.
    pub mode: CameraMode,
    /// The free camera's pose (kept while following, so that switching back resumes it).
    pub free: CameraPose,
    /// Free flight speed, metres per second.
    pub speed_m_s: f64,
    /// Flythrough time, seconds.
    pub time_s: f64,
    /// Whether flythrough time runs.
    pub playing: bool,
}

impl ViewerCamera {
    /// Following the flythrough from time 0, playing; the free camera waits at `start`.
    pub fn new(start: CameraPose) -> Self {
        ViewerCamera { mode: CameraMode::Follow, free: start, speed_m_s: 50.0, time_s: 0.0, playing: true }
    }

    /// Advances by `dt_s` of wall time: flythrough time if playing (looping over `duration_s`),
    /// and the free camera by `input` (kept above `ground`).
    pub fn update(&mut self, dt_s: f64, duration_s: f64, input: &FlyInput, ground: &Heightmap) {
        if self.playing {
            self.time_s += dt_s;
            if self.time_s > duration_s {
                self.time_s = if duration_s > 0.0 { self.time_s.rem_euclid(duration_s) } else { 0.0 };
            }
        }
        if self.mode != CameraMode::Free {
            return;
        }
        let pose = &mut self.free;
        pose.heading_deg = (pose.heading_deg + input.look.0 * DEGREES_PER_PIXEL).rem_euclid(360.0);
        pose.pitch_deg = (pose.pitch_deg - input.look.1 * DEGREES_PER_PIXEL).clamp(-MAX_PITCH_DEG, MAX_PITCH_DEG);
        pose.roll_deg = 0.0;
        let (forward, right, _) = pose.basis();
        let speed = self.speed_m_s * if input.fast { FAST } else { 1.0 };
        let motion = forward * input.forward + right * input.right + DVec3::Z * input.up;
        pose.position += motion * speed * dt_s;
        let xy = pose.position.truncate();
        if ground.contains(xy) {
            pose.position.z = pose.position.z.max(ground.height_at(xy) + MIN_CLEARANCE_M);
        }
    }

    /// Switches between following and free flight; free flight starts where the flythrough
    /// is now (`current`), so the view does not jump.
    pub fn toggle_mode(&mut self, current: CameraPose) {
        self.mode = match self.mode {
            CameraMode::Follow => {
                self.free = CameraPose { roll_deg: 0.0, ..current };
                CameraMode::Free
            }
            CameraMode::Free => CameraMode::Follow,
        };
    }

    /// The pose to draw, given the flythrough's pose at `time_s`.
    pub fn pose(&self, flythrough: CameraPose) -> CameraPose {
        match self.mode {
            CameraMode::Follow => flythrough,
            CameraMode::Free => self.free,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> Heightmap {
        Heightmap::from_rows_north_first(2, 2, &[10.0; 4], glam::DVec2::ZERO, glam::DVec2::splat(1000.0))
    }

    fn free_at(position: DVec3, heading_deg: f64) -> ViewerCamera {
        let mut c = ViewerCamera::new(CameraPose { position, heading_deg, pitch_deg: 0.0, roll_deg: 0.0 });
        c.mode = CameraMode::Free;
        c.speed_m_s = 10.0;
        c
    }

    #[test]
    fn forward_flies_along_the_heading_at_the_set_speed() {
        let mut c = free_at(DVec3::new(500.0, 500.0, 100.0), 90.0);
        c.update(2.0, 10.0, &FlyInput { forward: 1.0, ..Default::default() }, &flat());
        assert!((c.free.position - DVec3::new(520.0, 500.0, 100.0)).length() < 1e-9, "{:?}", c.free.position);
        c.update(1.0, 10.0, &FlyInput { right: 1.0, fast: true, ..Default::default() }, &flat());
        assert!((c.free.position - DVec3::new(520.0, 450.0, 100.0)).length() < 1e-9, "east-facing, right is south: {:?}", c.free.position);
    }

    #[test]
    fn looking_turns_and_pitch_stops_short_of_vertical() {
        let mut c = free_at(DVec3::new(500.0, 500.0, 100.0), 350.0);
        c.update(0.0, 10.0, &FlyInput { look: (100.0, -10_000.0), ..Default::default() }, &flat());
        assert!((c.free.heading_deg - 5.0).abs() < 1e-9, "heading wraps: {}", c.free.heading_deg);
        assert_eq!(c.free.pitch_deg, MAX_PITCH_DEG);
    }

    #[test]
    fn the_free_camera_stays_above_the_ground() {
        let mut c = free_at(DVec3::new(500.0, 500.0, 15.0), 0.0);
        c.update(10.0, 10.0, &FlyInput { up: -1.0, ..Default::default() }, &flat());
        assert_eq!(c.free.position.z, 10.0 + MIN_CLEARANCE_M);
    }

    #[test]
    fn playing_loops_over_the_flythrough_and_pausing_holds_time() {
        let mut c = ViewerCamera::new(CameraPose::looking_at(DVec3::ZERO, DVec3::Y));
        c.update(7.0, 5.0, &FlyInput::default(), &flat());
        assert!((c.time_s - 2.0).abs() < 1e-9, "{}", c.time_s);
        c.playing = false;
        c.update(1.0, 5.0, &FlyInput::default(), &flat());
        assert!((c.time_s - 2.0).abs() < 1e-9);
    }

    #[test]
    fn going_free_starts_from_the_flythrough_pose() {
        let mut c = ViewerCamera::new(CameraPose::looking_at(DVec3::ZERO, DVec3::Y));
        let now = CameraPose { position: DVec3::new(1.0, 2.0, 3.0), heading_deg: 40.0, pitch_deg: -5.0, roll_deg: 12.0 };
        assert_eq!(c.pose(now), now);
        c.toggle_mode(now);
        assert_eq!(c.mode, CameraMode::Free);
        assert_eq!(c.pose(now).position, now.position);
        assert_eq!(c.pose(now).roll_deg, 0.0, "free flight is level");
        c.toggle_mode(now);
        assert_eq!(c.pose(now), now);
    }
}
