//! Where each tree leaves the near mode for the cheaper far mode, by distance or by its size
//! on screen, whichever comes first; where, nearer, it leaves the main mode for the mid mode,
//! by its size on screen; and where, past the forest's fade, it is not drawn at all.

use crate::scenario::ImpostorParams;

/// Where the crossfade band to the far mode begins, as a fraction of the switch distance.
pub(super) const FADE_FROM: f64 = 0.8;

/// Where a tree leaves the near mode for the far one: at `far_distance_m`, or nearer where its
/// bounding sphere spans fewer than `far_below_px` pixels, whichever comes first. The shader
/// (`crossfade_discards`) evaluates the same rule from `SpeciesUniforms::lod.xy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarSwitch {
    /// The switch distance cap, metres.
    pub far_distance_m: f64,
    /// Metres of distance per metre of bounding radius at which a sphere spans the screen
    /// size: 2 / (far_below_px · pixel angle), or `f32::MAX` with the size rule off.
    pub metres_per_radius: f64,
    /// The same for the mid mode's size, `mid_below_px` (`f32::MAX`: no mid mode).
    pub mid_metres_per_radius: f64,
}

impl FarSwitch {
    /// The rule for `params` at `pixel_angle` radians per pixel (2·tan(fov_y/2) / height).
    pub fn new(params: &ImpostorParams, pixel_angle: f64) -> Self {
        let per_radius = |px: f64| if px > 0.0 && pixel_angle > 0.0 { (2.0 / (px * pixel_angle)).min(f64::from(f32::MAX)) } else { f64::from(f32::MAX) };
        FarSwitch { far_distance_m: params.far_distance_m, metres_per_radius: per_radius(params.far_below_px), mid_metres_per_radius: per_radius(params.mid_below_px) }
    }

    /// Whether trees take the mid mode anywhere.
    pub fn has_mid(&self) -> bool {
        self.mid_metres_per_radius < f64::from(f32::MAX)
    }

    /// The distance at which a tree of bounding radius `radius_m` has crossed from the main
    /// mode into the mid mode, its band starting at `FADE_FROM` times this: where it spans
    /// `mid_below_px`, but no farther than where the far mode's band begins, so that a tree is
    /// in one band at most. The shader (`crossfade_discards`) evaluates the same rule.
    pub fn mid_distance_m(&self, radius_m: f64) -> f64 {
        (self.mid_metres_per_radius * radius_m).min(FADE_FROM * self.distance_m(radius_m))
    }

    /// The distance (metres, from the eye to the sphere's centre) at which a tree of bounding
    /// radius `radius_m` has crossed into the far mode; its crossfade band starts at
    /// `FADE_FROM` times this.
    pub fn distance_m(&self, radius_m: f64) -> f64 {
        self.far_distance_m.min(self.metres_per_radius * radius_m)
    }
}

/// Metres beyond the end of the forest's fade a tree must lie to be left out: more than the
/// shader's f32 distance can be off by, so that it would have discarded every pixel.
const FADE_SLACK_M: f64 = 0.01;

/// Whether a tree whose bounding sphere's centre lies `distance_m` from the eye, of radius
/// `radius_m`, lies wholly past the end of the forest's fade (`fade`: from, to, metres; to =
/// 0: no fade), where `faded_out` (shaders/lightfield.inc.wgsl) dithers away every pixel of
/// it: by the distance of the sphere's centre for an impostor, of each pixel for a mesh, which
/// lies no nearer than the sphere. Such a tree is not drawn at all.
pub fn past_fade(distance_m: f64, radius_m: f64, fade: (f64, f64)) -> bool {
    fade.1 > 0.0 && distance_m - radius_m > fade.1 + FADE_SLACK_M
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(far_distance_m: f64, far_below_px: f64) -> ImpostorParams {
        ImpostorParams { far_distance_m, far_below_px, ..Default::default() }
    }

    #[test]
    fn a_tree_switches_where_its_sphere_spans_the_screen_size_or_at_the_far_distance() {
        // 60° vertical field of view on 360 rows: 2·tan(30°)/360 radians a pixel.
        let pixel_angle = 2.0 * 30f64.to_radians().tan() / 360.0;
        let s = FarSwitch::new(&params(600.0, 48.0), pixel_angle);
        // A 12 m sphere spans 2·12/(d·pa) pixels: 48 of them at 24/(48·pa) ≈ 155.9 m.
        let d = s.distance_m(12.0);
        assert!((d - 155.88457).abs() < 1e-4, "{d}");
        assert!((2.0 * 12.0 / (d * pixel_angle) - 48.0).abs() < 1e-9);
        // A sphere twice as large switches twice as far away; a huge one at the cap.
        assert!((s.distance_m(24.0) - 2.0 * d).abs() < 1e-9);
        assert_eq!(s.distance_m(1000.0), 600.0);
        // Twice the resolution (half the pixel angle) moves the switch out twice as far.
        assert!((FarSwitch::new(&params(600.0, 48.0), pixel_angle / 2.0).distance_m(12.0) - 2.0 * d).abs() < 1e-9);
    }

    #[test]
    fn a_zero_screen_size_leaves_the_far_distance_alone() {
        let s = FarSwitch::new(&params(300.0, 0.0), 0.003);
        assert_eq!(s.distance_m(1.0), 300.0);
        assert_eq!(s.distance_m(1.0e6), 300.0);
        assert_eq!(s.metres_per_radius, f64::from(f32::MAX));
    }

    #[test]
    fn only_trees_wholly_past_the_forests_fade_are_left_out() {
        let fade = (1200.0, 1500.0);
        // Its sphere reaches inside the band: drawn (some pixels may survive the dither).
        assert!(!past_fade(1505.0, 10.0, fade));
        assert!(!past_fade(1510.0, 10.0, fade));
        // Wholly past it, by more than the shader's rounding: left out.
        assert!(past_fade(1510.1, 10.0, fade));
        assert!(past_fade(4000.0, 20.0, fade));
        // Inside the band or before it, and without a fade, never.
        assert!(!past_fade(1300.0, 10.0, fade));
        assert!(!past_fade(1.0e6, 10.0, (0.0, 0.0)));
    }

    #[test]
    fn a_tree_takes_the_mid_mode_where_it_spans_the_mid_size_and_never_inside_the_far_band() {
        let pixel_angle = 2.0 * 30f64.to_radians().tan() / 360.0;
        let p = ImpostorParams { far_distance_m: 600.0, far_below_px: 24.0, mid_below_px: 64.0, ..Default::default() };
        let s = FarSwitch::new(&p, pixel_angle);
        assert!(s.has_mid());
        // A 12 m sphere spans 64 px at 24/(64·pa) ≈ 58.46 m, before the far band (24 px at
        // 155.9 m, band from 124.7 m).
        let d = s.mid_distance_m(12.0);
        assert!((2.0 * 12.0 / (d * pixel_angle) - 64.0).abs() < 1e-9, "{d}");
        assert!(d < FADE_FROM * s.distance_m(12.0));
        // A far distance nearer than the mid size: the mid band ends where the far band begins.
        let s = FarSwitch::new(&ImpostorParams { far_distance_m: 50.0, ..p }, pixel_angle);
        assert_eq!(s.mid_distance_m(12.0), FADE_FROM * 50.0);
        // 0 turns it off.
        assert!(!FarSwitch::new(&ImpostorParams { mid_below_px: 0.0, ..p }, pixel_angle).has_mid());
    }
}
