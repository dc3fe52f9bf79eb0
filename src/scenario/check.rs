//! Range checks run while a scenario is deserialised.
//!
//! Each function is a serde `deserialize_with` hook: it reads the value, rejects NaN, infinities
//! and values out of range with a message that states the allowed range, and so the RON
//! deserialiser reports the error at the value's line and column, and `serde_path_to_error`
//! names the field. Bounds exist so that no scenario can ask for unbounded work or memory.

use super::{CameraKeyframe, IMAGE_SIDE, Look, SunKeyframe};
use serde::de::{Deserialize, Deserializer, Error};
use time::OffsetDateTime;

/// Largest world coordinate accepted, metres (a 100,000 km frame: far beyond any terrain).
pub(super) const WORLD_LIMIT_M: f64 = 1.0e8;
/// Largest terrain extent, metres.
const EXTENT_LIMIT_M: f64 = 1.0e7;
/// Heights outside ±20 km are not terrain.
const HEIGHT_LIMIT_M: f64 = 20_000.0;
/// Largest simulation time, seconds (ten days).
pub(super) const TIME_LIMIT_S: f64 = 864_000.0;
/// Most keyframes in a list.
const MAX_KEYFRAMES: usize = 50_000;

/// Checks `lo ≤ v ≤ hi` (or `lo < v` when `lo_open`) and that `v` is finite.
pub(super) fn in_range(v: f64, lo: f64, hi: f64, lo_open: bool, what: &str) -> Result<f64, String> {
    if !v.is_finite() {
        return Err(format!("{what} must be a finite number, got {v}"));
    }
    let above_lo = if lo_open { v > lo } else { v >= lo };
    if !above_lo || v > hi {
        let open = if lo_open { "(" } else { "[" };
        return Err(format!("{what} must be in {open}{lo}, {hi}], got {v}"));
    }
    Ok(v)
}

macro_rules! bounded_f64 {
    ($(#[$doc:meta])* $name:ident, $lo:expr, $hi:expr, $lo_open:expr, $what:literal) => {
        $(#[$doc])*
        pub fn $name<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            let v = f64::deserialize(d)?;
            in_range(v, $lo, $hi, $lo_open, $what).map_err(D::Error::custom)
        }
    };
}

bounded_f64!(latitude_deg, -90.0, 90.0, false, "latitude");
bounded_f64!(longitude_deg, -180.0, 180.0, false, "longitude");
bounded_f64!(time_scale, 0.0, 86_400.0, false, "time scale");
bounded_f64!(time_s, 0.0, TIME_LIMIT_S, false, "time");
bounded_f64!(azimuth_deg, -360.0, 360.0, false, "angle");
bounded_f64!(elevation_deg, -90.0, 90.0, false, "elevation");
bounded_f64!(dt_s, 1.0e-4, 1.0, false, "timestep");
bounded_f64!(budget_ms, 0.0, 10_000.0, true, "budget");
bounded_f64!(distance_m, 100.0, 1.0e6, false, "distance");
bounded_f64!(fov_deg, 1.0, 150.0, false, "field of view");
bounded_f64!(exposure, 0.0, 100.0, true, "exposure");
bounded_f64!(max_gap_s, 0.0, 3_600.0, true, "longest gap");

/// An optional latitude, degrees in [-90, 90].
pub fn optional_latitude_deg<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    let v = Option::<f64>::deserialize(d)?;
    v.map(|v| in_range(v, -90.0, 90.0, false, "latitude")).transpose().map_err(D::Error::custom)
}

/// An optional longitude, degrees in [-180, 180].
pub fn optional_longitude_deg<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    let v = Option::<f64>::deserialize(d)?;
    v.map(|v| in_range(v, -180.0, 180.0, false, "longitude")).transpose().map_err(D::Error::custom)
}

/// Optional flythrough duration, in [0, ten days].
pub fn optional_duration_s<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    let v = Option::<f64>::deserialize(d)?;
    v.map(|v| in_range(v, 0.0, TIME_LIMIT_S, false, "duration"))
        .transpose()
        .map_err(D::Error::custom)
}

/// Terrain extent: both sides positive and at most 10,000 km.
pub fn extent_m<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
    let (x, y) = <(f64, f64)>::deserialize(d)?;
    let x = in_range(x, 0.0, EXTENT_LIMIT_M, true, "east-west size").map_err(D::Error::custom)?;
    let y = in_range(y, 0.0, EXTENT_LIMIT_M, true, "north-south size").map_err(D::Error::custom)?;
    Ok((x, y))
}

/// An optional height, metres within ±20 km.
pub fn optional_height_m<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    let v = Option::<f64>::deserialize(d)?;
    v.map(|v| in_range(v, -HEIGHT_LIMIT_M, HEIGHT_LIMIT_M, false, "sea level")).transpose().map_err(D::Error::custom)
}

/// Height range (min, max) with min ≤ max, both within ±20 km.
pub fn height_range_m<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
    let (lo, hi) = <(f64, f64)>::deserialize(d)?;
    let lo = in_range(lo, -HEIGHT_LIMIT_M, HEIGHT_LIMIT_M, false, "minimum height")
        .map_err(D::Error::custom)?;
    let hi = in_range(hi, -HEIGHT_LIMIT_M, HEIGHT_LIMIT_M, false, "maximum height")
        .map_err(D::Error::custom)?;
    if lo > hi {
        return Err(D::Error::custom(format!(
            "minimum height {lo} is above maximum height {hi}"
        )));
    }
    Ok((lo, hi))
}

fn world_coord<E: Error>(v: f64, axis: &str) -> Result<f64, E> {
    in_range(v, -WORLD_LIMIT_M, WORLD_LIMIT_M, false, axis).map_err(E::custom)
}

/// A horizontal world position, metres.
pub fn world_xy_m<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
    let (x, y) = <(f64, f64)>::deserialize(d)?;
    Ok((world_coord(x, "x")?, world_coord(y, "y")?))
}

/// A world position, metres.
pub fn world_xyz_m<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64, f64), D::Error> {
    let (x, y, z) = <(f64, f64, f64)>::deserialize(d)?;
    Ok((world_coord(x, "x")?, world_coord(y, "y")?, world_coord(z, "z")?))
}

/// Chunk side in cells: a power of two from 8 to 256.
pub fn chunk_cells<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let v = u32::deserialize(d)?;
    if !(8..=256).contains(&v) || !v.is_power_of_two() {
        return Err(D::Error::custom(format!(
            "chunk_cells must be a power of two from 8 to 256, got {v}"
        )));
    }
    Ok(v)
}

/// Image size: each side from 16 to 8192 pixels.
pub fn image_size<'de, D: Deserializer<'de>>(d: D) -> Result<(u32, u32), D::Error> {
    let (w, h) = <(u32, u32)>::deserialize(d)?;
    check_image_size(w, h).map_err(D::Error::custom)
}

/// Checks an image size against [`IMAGE_SIDE`].
pub fn check_image_size(w: u32, h: u32) -> Result<(u32, u32), String> {
    for (v, side) in [(w, "width"), (h, "height")] {
        if !IMAGE_SIDE.contains(&v) {
            return Err(format!(
                "image {side} must be from {} to {} pixels, got {v}",
                IMAGE_SIDE.start(),
                IMAGE_SIDE.end()
            ));
        }
    }
    Ok((w, h))
}

/// An RFC 3339 time, such as "2026-06-21T17:00:00Z".
pub fn rfc3339<'de, D: Deserializer<'de>>(d: D) -> Result<OffsetDateTime, D::Error> {
    let s = String::deserialize(d)?;
    parse_utc(&s).map_err(D::Error::custom)
}

/// Parses an RFC 3339 time; the message says what is expected.
pub fn parse_utc(s: &str) -> Result<OffsetDateTime, String> {
    OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339)
        .map_err(|e| format!("expected an RFC 3339 time such as \"2026-06-21T17:00:00Z\", got {s:?}: {e}"))
}

/// Keyframe times must increase strictly, so that every time has one interpolation interval.
fn check_increasing<E: Error>(times: impl Iterator<Item = f64>, len: usize) -> Result<(), E> {
    if len == 0 {
        return Err(E::custom("at least one keyframe is needed"));
    }
    if len > MAX_KEYFRAMES {
        return Err(E::custom(format!("at most {MAX_KEYFRAMES} keyframes, got {len}")));
    }
    let mut prev: Option<f64> = None;
    for (i, t) in times.enumerate() {
        if let Some(p) = prev
            && t <= p
        {
            return Err(E::custom(format!(
                "keyframe times must increase: keyframe {i} has t = {t} after t = {p}"
            )));
        }
        prev = Some(t);
    }
    Ok(())
}

/// Sun keyframes: at least one, times strictly increasing.
pub fn sun_keyframes<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<SunKeyframe>, D::Error> {
    let keys = Vec::<SunKeyframe>::deserialize(d)?;
    check_increasing::<D::Error>(keys.iter().map(|k| k.t), keys.len())?;
    Ok(keys)
}

/// Camera keyframes: at least one, times strictly increasing, and a look-at point that is not
/// the camera's own position.
pub fn camera_keyframes<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<CameraKeyframe>, D::Error> {
    let keys = Vec::<CameraKeyframe>::deserialize(d)?;
    check_increasing::<D::Error>(keys.iter().map(|k| k.t), keys.len())?;
    for (i, k) in keys.iter().enumerate() {
        if let Look::At(p) = k.look {
            let (dx, dy, dz) = (p.0 - k.position.0, p.1 - k.position.1, p.2 - k.position.2);
            if (dx * dx + dy * dy + dz * dz).sqrt() < 1e-3 {
                return Err(D::Error::custom(format!(
                    "keyframe {i} looks at its own position"
                )));
            }
        }
    }
    Ok(keys)
}

macro_rules! bounded_u32 {
    ($name:ident, $lo:expr, $hi:expr, $what:literal) => {
        /// An integer in the stated range.
        pub fn $name<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
            let v = u32::deserialize(d)?;
            if !($lo..=$hi).contains(&v) {
                return Err(D::Error::custom(format!(concat!($what, " must be from {} to {}, got {}"), $lo, $hi, v)));
            }
            Ok(v)
        }
    };
}

bounded_u32!(branch_levels, 1, 4, "branch_levels");
bounded_u32!(branches, 2, 16, "branches");
bounded_u32!(leaves, 1, 64, "leaves_per_branch");
bounded_u32!(views_n, 1, 16, "views_n");
bounded_u32!(iterations, 1, 16, "max_iterations");
bounded_u32!(ray_steps, 2, 256, "ray_steps");

bounded_f64!(tree_height_m, 0.0, 200.0, true, "tree height");
bounded_f64!(leaf_size, 0.005, 0.2, false, "leaf size");
bounded_f64!(tolerance, 0.0, 1.0, true, "tolerance");

/// Optional tree height, in (0, 200] metres.
pub fn optional_tree_height_m<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    let v = Option::<f64>::deserialize(d)?;
    v.map(|v| in_range(v, 0.0, 200.0, true, "tree height")).transpose().map_err(D::Error::custom)
}

/// A linear RGB colour, each channel in [0, 1].
pub fn color<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64, f64), D::Error> {
    let (r, g, b) = <(f64, f64, f64)>::deserialize(d)?;
    let c = |v, what| in_range(v, 0.0, 1.0, false, what).map_err(D::Error::custom);
    Ok((c(r, "red")?, c(g, "green")?, c(b, "blue")?))
}

/// View resolution: a power of two from 16 to 512.
pub fn view_resolution<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let v = u32::deserialize(d)?;
    if !(16..=512).contains(&v) || !v.is_power_of_two() {
        return Err(D::Error::custom(format!("view_resolution must be a power of two from 16 to 512, got {v}")));
    }
    Ok(v)
}

/// Depth bits: 8 or 16.
pub fn depth_bits<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let v = u32::deserialize(d)?;
    if v != 8 && v != 16 {
        return Err(D::Error::custom(format!("depth_bits must be 8 or 16, got {v}")));
    }
    Ok(v)
}

bounded_f64!(density_per_ha, 0.0, 10_000.0, false, "density");
bounded_f64!(height_variation, 0.0, 0.9, false, "height variation");

/// A slope range (min, max) within [0, 90] degrees, min ≤ max.
pub fn slope_range<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
    let (lo, hi) = <(f64, f64)>::deserialize(d)?;
    let lo = in_range(lo, 0.0, 90.0, false, "minimum slope").map_err(D::Error::custom)?;
    let hi = in_range(hi, 0.0, 90.0, false, "maximum slope").map_err(D::Error::custom)?;
    if lo > hi {
        return Err(D::Error::custom(format!("minimum slope {lo} is above maximum slope {hi}")));
    }
    Ok((lo, hi))
}
bounded_f64!(forest_distance_m, 0.0, 100_000.0, false, "forest distance");
bounded_f64!(near_shadow_m, 0.0, 1_500.0, false, "near shadow distance");
bounded_f64!(haze_height_m, 100.0, 1.0e6, false, "haze scale height");
bounded_f64!(far_distance_m, 1.0, 100_000.0, false, "far distance");
bounded_f64!(far_below_px, 0.0, 4096.0, false, "far screen size");
bounded_f64!(mid_below_px, 0.0, 4096.0, false, "mid screen size");
bounded_f64!(tau, 0.0, 100.0, false, "tau");
bounded_f64!(unit, 0.0, 1.0, false, "value");
bounded_f64!(hot_spot_a2, 0.0, 50.0, false, "hot spot sharpness");
