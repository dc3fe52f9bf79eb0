//! The camera: flythrough paths through keyframes, evaluated at simulation time.
//!
//! Positions and angles follow Catmull-Rom splines with non-uniform knots (the keyframe
//! times): the curve passes through every keyframe and its velocity is continuous. Positions
//! stay f64 so that a flight far from the origin is as smooth as one near it.

use crate::scenario::{heading_pitch_deg, CameraKeyframe, FlythroughDesc, Look};
use glam::{DMat4, DVec3};

/// Where the camera is and where it looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// World position, metres (x east, y north, z up).
    pub position: DVec3,
    /// Degrees clockwise from north.
    pub heading_deg: f64,
    /// Degrees above the horizon.
    pub pitch_deg: f64,
    /// Degrees, right wing down positive.
    pub roll_deg: f64,
}

impl CameraPose {
    /// A pose at `position` looking at `target` (which must differ from it), roll 0.
    pub fn looking_at(position: DVec3, target: DVec3) -> Self {
        let (heading_deg, pitch_deg) = heading_pitch_deg(target - position);
        CameraPose { position, heading_deg, pitch_deg, roll_deg: 0.0 }
    }

    /// Unit (forward, right, up) vectors. Built from the angles, not from a world "up", so
    /// they stay orthonormal when looking straight down or up.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let (h, p, r) = (
            self.heading_deg.to_radians(),
            self.pitch_deg.to_radians(),
            self.roll_deg.to_radians(),
        );
        let forward = DVec3::new(h.sin() * p.cos(), h.cos() * p.cos(), p.sin());
        let right0 = DVec3::new(h.cos(), -h.sin(), 0.0);
        let up0 = right0.cross(forward);
        let right = right0 * r.cos() - up0 * r.sin();
        let up = up0 * r.cos() + right0 * r.sin();
        (forward, right, up)
    }

    /// View matrix with the camera at the origin: the GPU only ever sees positions relative to
    /// the camera, so precision does not depend on how far from the world origin it flies.
    pub fn view_from_camera_relative(&self) -> DMat4 {
        let (forward, _, up) = self.basis();
        DMat4::look_to_rh(DVec3::ZERO, forward, up)
    }
}


/// A flythrough: keyframe times and, per keyframe, position and unwrapped angles.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPath {
    times: Vec<f64>,
    positions: Vec<DVec3>,
    /// (heading, pitch, roll) with heading unwrapped so consecutive keys differ by < 180°.
    angles: Vec<DVec3>,
}

impl CameraPath {
    /// The path of a flythrough (the scenario guarantees ≥ 1 keyframe, increasing times).
    pub fn from_desc(desc: &FlythroughDesc) -> Self {
        Self::from_keyframes(&desc.keyframes)
    }

    /// The path through `keys`.
    pub fn from_keyframes(keys: &[CameraKeyframe]) -> Self {
        let mut angles: Vec<DVec3> = Vec::with_capacity(keys.len());
        for k in keys {
            let (h, p, r) = k.look.angles_from(k.position);
            let h = match angles.last() {
                Some(prev) => prev.x + ((h - prev.x + 180.0).rem_euclid(360.0) - 180.0),
                None => h,
            };
            angles.push(DVec3::new(h, p, r));
        }
        CameraPath {
            times: keys.iter().map(|k| k.t).collect(),
            positions: keys.iter().map(|k| DVec3::from(k.position)).collect(),
            angles,
        }
    }

    /// The pose at simulation time `t`; before the first and after the last keyframe the
    /// camera holds still.
    pub fn at(&self, t: f64) -> CameraPose {
        let position = hermite(&self.times, &self.positions, t);
        let a = hermite(&self.times, &self.angles, t);
        CameraPose {
            position,
            heading_deg: a.x.rem_euclid(360.0),
            pitch_deg: a.y.clamp(-90.0, 90.0),
            roll_deg: a.z,
        }
    }

    /// The pose at `t` as a keyframe with its angles, as a flight track records it.
    pub fn keyframe_at(&self, t: f64) -> CameraKeyframe {
        let p = self.at(t);
        CameraKeyframe {
            t,
            position: p.position.into(),
            look: Look::Angles { heading_deg: p.heading_deg, pitch_deg: p.pitch_deg, roll_deg: p.roll_deg },
        }
    }
}

/// Catmull-Rom tangent at key `i` (per second): central difference over the neighbours,
/// one-sided at the ends.
fn tangent(times: &[f64], values: &[DVec3], i: usize) -> DVec3 {
    let n = values.len();
    let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
    if a == b {
        return DVec3::ZERO;
    }
    (values[b] - values[a]) / (times[b] - times[a])
}

/// Cubic Hermite interpolation through (times, values) with Catmull-Rom tangents.
fn hermite(times: &[f64], values: &[DVec3], t: f64) -> DVec3 {
    let n = values.len();
    if n == 0 {
        return DVec3::ZERO;
    }
    if n == 1 || t <= times[0] {
        return values[0];
    }
    if t >= times[n - 1] {
        return values[n - 1];
    }
    let i = times.partition_point(|&k| k <= t) - 1;
    let h = times[i + 1] - times[i];
    let s = (t - times[i]) / h;
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    values[i] * h00
        + tangent(times, values, i) * (h10 * h)
        + values[i + 1] * h01
        + tangent(times, values, i + 1) * (h11 * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(t: f64, p: (f64, f64, f64), look: Look) -> CameraKeyframe {
        CameraKeyframe { t, position: p, look }
    }
    fn angles(h: f64, p: f64) -> Look {
        Look::Angles { heading_deg: h, pitch_deg: p, roll_deg: 0.0 }
    }

    #[test]
    fn passes_through_keyframes() {
        let keys = [
            key(0.0, (0.0, 0.0, 100.0), angles(0.0, 0.0)),
            key(2.0, (50.0, 10.0, 120.0), angles(90.0, -10.0)),
            key(5.0, (80.0, 90.0, 90.0), angles(180.0, 5.0)),
        ];
        let path = CameraPath::from_keyframes(&keys);
        for k in &keys {
            let p = path.at(k.t);
            assert!((p.position - DVec3::from(k.position)).length() < 1e-9);
        }
        assert!((path.at(2.0).heading_deg - 90.0).abs() < 1e-9);
    }

    #[test]
    fn evenly_spaced_collinear_keys_give_uniform_motion() {
        let keys: Vec<_> =
            (0..4).map(|i| key(i as f64, (10.0 * i as f64, 0.0, 0.0), angles(0.0, 0.0))).collect();
        let path = CameraPath::from_keyframes(&keys);
        assert!((path.at(1.25).position.x - 12.5).abs() < 1e-9);
        assert!((path.at(2.5).position.x - 25.0).abs() < 1e-9);
    }

    #[test]
    fn velocity_is_continuous_at_keyframes() {
        let keys = [
            key(0.0, (0.0, 0.0, 0.0), angles(0.0, 0.0)),
            key(1.0, (10.0, 5.0, 0.0), angles(0.0, 0.0)),
            key(3.0, (0.0, 20.0, 5.0), angles(0.0, 0.0)),
        ];
        let path = CameraPath::from_keyframes(&keys);
        let e = 1e-6;
        let left = (path.at(1.0).position - path.at(1.0 - e).position) / e;
        let right = (path.at(1.0 + e).position - path.at(1.0).position) / e;
        assert!((left - right).length() < 1e-3, "{left} vs {right}");
    }

    #[test]
    fn heading_turns_the_short_way_round() {
        let keys = [key(0.0, (0.0, 0.0, 0.0), angles(350.0, 0.0)), key(1.0, (1.0, 0.0, 0.0), angles(10.0, 0.0))];
        let h = CameraPath::from_keyframes(&keys).at(0.5).heading_deg;
        assert!(h < 1e-6 || h > 360.0 - 1e-6, "{h}");
    }

    #[test]
    fn look_at_points_forward_at_the_target() {
        let keys = [key(0.0, (100.0, 200.0, 300.0), Look::At((400.0, 600.0, 0.0)))];
        let pose = CameraPath::from_keyframes(&keys).at(0.0);
        let want = (DVec3::new(400.0, 600.0, 0.0) - pose.position).normalize();
        assert!((pose.basis().0 - want).length() < 1e-9);
    }

    #[test]
    fn basis_is_orthonormal_even_looking_straight_down() {
        for pitch in [-90.0, -45.0, 0.0, 89.999, 90.0] {
            let pose = CameraPose { position: DVec3::ZERO, heading_deg: 33.0, pitch_deg: pitch, roll_deg: 20.0 };
            let (f, r, u) = pose.basis();
            for v in [f, r, u] {
                assert!((v.length() - 1.0).abs() < 1e-12);
            }
            assert!(f.dot(r).abs() < 1e-12 && f.dot(u).abs() < 1e-12 && r.dot(u).abs() < 1e-12);
            assert!((r.cross(u) + f).length() < 1e-12, "right-handed: right × up = −forward");
        }
    }
}
