//! Where each tree leaves the near mode for the cheaper far mode: by distance, or by its size
//! on screen, whichever comes first.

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
}

impl FarSwitch {
    /// The rule for `params` at `pixel_angle` radians per pixel (2·tan(fov_y/2) / height).
    pub fn new(params: &ImpostorParams, pixel_angle: f64) -> Self {
        let by_size = params.far_below_px > 0.0 && pixel_angle > 0.0;
        let metres_per_radius = if by_size { (2.0 / (params.far_below_px * pixel_angle)).min(f64::from(f32::MAX)) } else { f64::from(f32::MAX) };
        FarSwitch { far_distance_m: params.far_distance_m, metres_per_radius }
    }

    /// The distance (metres, from the eye to the sphere's centre) at which a tree of bounding
    /// radius `radius_m` has crossed into the far mode; its crossfade band starts at
    /// `FADE_FROM` times this.
    pub fn distance_m(&self, radius_m: f64) -> f64 {
        self.far_distance_m.min(self.metres_per_radius * radius_m)
    }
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
}
