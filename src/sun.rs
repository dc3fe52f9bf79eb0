//! Where the sun is: NOAA's solar position algorithm and the scenario's sun path.
//!
//! The algorithm is the one of NOAA's Solar Calculator spreadsheet (after Meeus, "Astronomical
//! Algorithms", ch. 25 low-accuracy solar coordinates), good to about 0.01° between 1800 and
//! 2100. `sylva sun` and the renderer both call [`solar_position`].

use crate::geo::GeoFrame;
use crate::scenario::{SunDesc, SunKeyframe};
use glam::DVec3;
use time::OffsetDateTime;

/// The sun as seen from a place on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunPosition {
    /// Degrees clockwise from north, in [0, 360).
    pub azimuth_deg: f64,
    /// Apparent elevation above the horizon in degrees, corrected for atmospheric refraction.
    pub elevation_deg: f64,
}

impl SunPosition {
    /// Unit vector towards the sun in the world frame (x east, y north, z up).
    pub fn direction(&self) -> DVec3 {
        let (az, el) = (self.azimuth_deg.to_radians(), self.elevation_deg.to_radians());
        DVec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin())
    }
}

/// Julian day of a UTC time (days since noon UT, 1 January 4713 BC).
pub fn julian_day(utc: OffsetDateTime) -> f64 {
    let unix = utc.unix_timestamp() as f64 + f64::from(utc.nanosecond()) * 1e-9;
    unix / 86_400.0 + 2_440_587.5
}

/// The sun's apparent equatorial coordinates and the equation of time at a Julian day.
#[derive(Debug, Clone, Copy)]
pub struct SolarCoordinates {
    /// Apparent declination, degrees.
    pub declination_deg: f64,
    /// Apparent right ascension, degrees in [0, 360).
    pub right_ascension_deg: f64,
    /// Equation of time, minutes (apparent minus mean solar time).
    pub equation_of_time_min: f64,
}

/// NOAA's low-accuracy solar coordinates (Meeus ch. 25) at Julian day `jd`.
pub fn solar_coordinates(jd: f64) -> SolarCoordinates {
    let t = (jd - 2_451_545.0) / 36_525.0; // Julian centuries since J2000.0
    let l0 = (280.46646 + t * (36_000.76983 + t * 0.0003032)).rem_euclid(360.0);
    let m = 357.52911 + t * (35_999.05029 - 0.0001537 * t);
    let e = 0.016708634 - t * (0.000042037 + 0.0000001267 * t);
    let mr = m.to_radians();
    let center = mr.sin() * (1.914602 - t * (0.004817 + 0.000014 * t))
        + (2.0 * mr).sin() * (0.019993 - 0.000101 * t)
        + (3.0 * mr).sin() * 0.000289;
    let true_long = l0 + center;
    let omega = (125.04 - 1934.136 * t).to_radians();
    let apparent_long = (true_long - 0.00569 - 0.00478 * omega.sin()).to_radians();
    let mean_obliquity =
        23.0 + (26.0 + (21.448 - t * (46.815 + t * (0.00059 - t * 0.001813))) / 60.0) / 60.0;
    let obliquity = (mean_obliquity + 0.00256 * omega.cos()).to_radians();
    let declination = (obliquity.sin() * apparent_long.sin()).clamp(-1.0, 1.0).asin();
    let right_ascension = (obliquity.cos() * apparent_long.sin()).atan2(apparent_long.cos());
    let y = (obliquity / 2.0).tan().powi(2);
    let l0r = l0.to_radians();
    let eot = y * (2.0 * l0r).sin() - 2.0 * e * mr.sin()
        + 4.0 * e * y * mr.sin() * (2.0 * l0r).cos()
        - 0.5 * y * y * (4.0 * l0r).sin()
        - 1.25 * e * e * (2.0 * mr).sin();
    SolarCoordinates {
        declination_deg: declination.to_degrees(),
        right_ascension_deg: right_ascension.to_degrees().rem_euclid(360.0),
        equation_of_time_min: 4.0 * eot.to_degrees(),
    }
}

/// Atmospheric refraction in degrees for a geometric elevation in degrees (NOAA's piecewise
/// fit for a standard atmosphere). It lifts the sun by about 0.57° at the horizon.
pub fn refraction_deg(elevation_deg: f64) -> f64 {
    let e = elevation_deg;
    let arcsec = if e > 85.0 {
        0.0
    } else if e > 5.0 {
        let t = e.to_radians().tan();
        58.1 / t - 0.07 / t.powi(3) + 0.000086 / t.powi(5)
    } else if e > -0.575 {
        1735.0 + e * (-518.2 + e * (103.4 + e * (-12.79 + e * 0.711)))
    } else {
        -20.772 / e.to_radians().tan()
    };
    arcsec / 3600.0
}

/// The sun's apparent position from latitude and longitude (degrees, north and east positive)
/// at a UTC time.
pub fn solar_position(lat_deg: f64, lon_deg: f64, utc: OffsetDateTime) -> SunPosition {
    let c = solar_coordinates(julian_day(utc));
    let utc_minutes = f64::from(utc.hour()) * 60.0
        + f64::from(utc.minute())
        + (f64::from(utc.second()) + f64::from(utc.nanosecond()) * 1e-9) / 60.0;
    let true_solar_min = (utc_minutes + c.equation_of_time_min + 4.0 * lon_deg).rem_euclid(1440.0);
    let hour_angle = (true_solar_min / 4.0 - 180.0).to_radians();
    let (lat, dec) = (lat_deg.to_radians(), c.declination_deg.to_radians());
    let cos_zenith = (lat.sin() * dec.sin() + lat.cos() * dec.cos() * hour_angle.cos()).clamp(-1.0, 1.0);
    let elevation = 90.0 - cos_zenith.acos().to_degrees();
    // atan2 form of the azimuth: well defined at the poles and with the sun at the zenith.
    let azimuth = hour_angle
        .sin()
        .atan2(hour_angle.cos() * lat.sin() - dec.tan() * lat.cos())
        .to_degrees()
        + 180.0;
    SunPosition {
        azimuth_deg: azimuth.rem_euclid(360.0),
        elevation_deg: elevation + refraction_deg(elevation),
    }
}

/// Where on the Earth a geographic sun is computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SunPlace {
    /// A fixed latitude and longitude, degrees (north, east).
    Fixed {
        /// Latitude, degrees north.
        lat_deg: f64,
        /// Longitude, degrees east.
        lon_deg: f64,
    },
    /// Wherever the camera is, through the terrain's place on the Earth: a long flight sees
    /// the sun of the ground it is over.
    Camera(GeoFrame),
}

impl SunPlace {
    /// Latitude and longitude for a camera at world position `camera_m`.
    fn lat_lon(&self, camera_m: DVec3) -> (f64, f64) {
        match self {
            SunPlace::Fixed { lat_deg, lon_deg } => (*lat_deg, *lon_deg),
            SunPlace::Camera(frame) => frame.to_geo(camera_m.truncate()),
        }
    }
}

/// The scenario's sun as a function of simulation time (and, for a sun that follows the
/// camera, of where the camera is).
#[derive(Debug, Clone, PartialEq)]
pub enum SunPath {
    /// A place on Earth and the UTC time at simulation time 0.
    Geographic {
        /// Where the sun is computed.
        place: SunPlace,
        /// UTC time at simulation time 0.
        start: OffsetDateTime,
        /// Sun seconds per simulation second.
        time_scale: f64,
    },
    /// Explicit keyframes, sorted by time (the scenario guarantees at least one).
    Keyframes(Vec<SunKeyframe>),
}

impl SunPath {
    /// The path a scenario describes; `geo` is its terrain's place on the Earth, which a sun
    /// without its own latitude and longitude follows (the scenario guarantees it then exists).
    pub fn from_desc(desc: &SunDesc, geo: Option<GeoFrame>) -> Self {
        match desc {
            SunDesc::Geographic { lat_deg, lon_deg, start_utc, time_scale } => SunPath::Geographic {
                place: match (lat_deg, lon_deg, geo) {
                    (Some(lat_deg), Some(lon_deg), _) => SunPlace::Fixed { lat_deg: *lat_deg, lon_deg: *lon_deg },
                    (_, _, Some(frame)) => SunPlace::Camera(frame),
                    // Unreachable for a loaded scenario; the world origin's sun is a safe stand-in.
                    (_, _, None) => SunPlace::Fixed { lat_deg: 0.0, lon_deg: 0.0 },
                },
                start: *start_utc,
                time_scale: *time_scale,
            },
            SunDesc::Keyframes(k) => SunPath::Keyframes(k.clone()),
        }
    }

    /// The sun at simulation time `t` for a camera at `camera_m`, with its clock moved by
    /// `shift_s` seconds: real UTC seconds for a geographic sun, keyframe seconds for
    /// keyframes (the viewer's sun slider).
    pub fn at_shifted(&self, t: f64, camera_m: DVec3, shift_s: f64) -> SunPosition {
        match self {
            SunPath::Geographic { place, start, time_scale } => {
                let offset = time::Duration::seconds_f64(t * time_scale + shift_s);
                let (lat, lon) = place.lat_lon(camera_m);
                solar_position(lat, lon, start.saturating_add(offset))
            }
            SunPath::Keyframes(keys) => interpolate_keyframes(keys, t + shift_s),
        }
    }

    /// How far the viewer's sun slider reaches each way, seconds: half a day for a geographic
    /// sun, the keyframes' span for keyframes.
    pub fn shift_range_s(&self) -> f64 {
        match self {
            SunPath::Geographic { .. } => 12.0 * 3600.0,
            SunPath::Keyframes(keys) => keys.last().zip(keys.first()).map_or(0.0, |(l, f)| l.t - f.t),
        }
    }

    /// The sun at simulation time `t` seconds for a camera at world position `camera_m`
    /// (which only a sun that follows the camera reads).
    pub fn at(&self, t: f64, camera_m: DVec3) -> SunPosition {
        self.at_shifted(t, camera_m, 0.0)
    }
}

fn interpolate_keyframes(keys: &[SunKeyframe], t: f64) -> SunPosition {
    let to_pos = |k: &SunKeyframe| SunPosition {
        azimuth_deg: k.azimuth_deg.rem_euclid(360.0),
        elevation_deg: k.elevation_deg,
    };
    let Some(first) = keys.first() else {
        return SunPosition { azimuth_deg: 180.0, elevation_deg: 45.0 };
    };
    let i = keys.partition_point(|k| k.t <= t);
    if i == 0 {
        return to_pos(first);
    }
    if i == keys.len() {
        return to_pos(&keys[i - 1]);
    }
    let (a, b) = (&keys[i - 1], &keys[i]);
    let s = (t - a.t) / (b.t - a.t);
    // Shorter arc: the difference wrapped into [-180, 180).
    let daz = (b.azimuth_deg - a.azimuth_deg + 180.0).rem_euclid(360.0) - 180.0;
    SunPosition {
        azimuth_deg: (a.azimuth_deg + s * daz).rem_euclid(360.0),
        elevation_deg: a.elevation_deg + s * (b.elevation_deg - a.elevation_deg),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use time::macros::datetime;

    /// Meeus, "Astronomical Algorithms" (2nd ed., 1998), Example 25.a: 1992 October 13.0 TD
    /// (JDE 2448908.5): apparent declination −7°47'06" = −7.78507°, apparent right ascension
    /// 13h13m31.4s = 198.38083°. The low-accuracy method is stated to be good to 0.01°.
    #[test]
    fn meeus_example_25a() {
        let c = solar_coordinates(2_448_908.5);
        assert!((c.declination_deg - -7.78507).abs() < 0.01, "{c:?}");
        assert!((c.right_ascension_deg - 198.38083).abs() < 0.01, "{c:?}");
    }

    /// Reda & Andreas, "Solar Position Algorithm for Solar Radiation Applications", NREL/TP-560-
    /// 34302 (2003, rev. 2008), Table A4.1: 2003-10-17 12:30:30 local time (UTC−7) at
    /// 39.742476° N, 105.1786° W gives topocentric zenith 50.11162° (elevation 39.88838°) and
    /// azimuth 194.34024°. SPA's refraction is for 820 mbar and 11 °C, NOAA's for a standard
    /// atmosphere, which accounts for ~0.004°; the tolerance 0.03° covers that plus NOAA's
    /// stated 0.01° accuracy.
    #[test]
    fn nrel_spa_reference_case() {
        let p = solar_position(39.742476, -105.1786, datetime!(2003-10-17 19:30:30 UTC));
        assert!((p.elevation_deg - 39.88838).abs() < 0.03, "{p:?}");
        assert!((p.azimuth_deg - 194.34024).abs() < 0.03, "{p:?}");
    }

    #[test]
    fn june_solstice_noon_on_the_tropic_is_near_the_zenith() {
        // Declination at the June solstice equals the obliquity, 23.44°: at local solar noon
        // on the Tropic of Cancer the sun stands within a fraction of a degree of the zenith.
        let c = solar_coordinates(julian_day(datetime!(2026-06-21 12:00 UTC)));
        assert!((c.declination_deg - 23.44).abs() < 0.05, "{c:?}");
        let noon_utc_min = 12.0 * 60.0 - c.equation_of_time_min;
        let noon = datetime!(2026-06-21 0:00 UTC) + time::Duration::seconds_f64(noon_utc_min * 60.0);
        let p = solar_position(23.44, 0.0, noon);
        assert!(p.elevation_deg > 89.8, "{p:?}");
        assert!(p.elevation_deg.is_finite() && p.azimuth_deg.is_finite());
    }

    #[test]
    fn sun_rises_east_and_sets_west() {
        let morning = solar_position(36.6, -84.2, datetime!(2026-03-20 12:30 UTC));
        let evening = solar_position(36.6, -84.2, datetime!(2026-03-20 23:00 UTC));
        assert!((60.0..120.0).contains(&morning.azimuth_deg), "{morning:?}");
        assert!((240.0..300.0).contains(&evening.azimuth_deg), "{evening:?}");
    }

    #[test]
    fn refraction_is_continuous_and_half_a_degree_at_the_horizon() {
        assert!((refraction_deg(0.0) - 0.482).abs() < 0.01);
        for e in [-0.575, 5.0, 85.0] {
            let (a, b) = (refraction_deg(e - 1e-9), refraction_deg(e + 1e-9));
            assert!((a - b).abs() < 0.01, "jump at {e}: {a} vs {b}");
        }
    }

    #[test]
    fn keyframes_interpolate_along_the_short_arc() {
        let k = |t, az, el| SunKeyframe { t, azimuth_deg: az, elevation_deg: el };
        let path = SunPath::Keyframes(vec![k(0.0, 350.0, 10.0), k(10.0, 10.0, 30.0)]);
        let mid = path.at(5.0, DVec3::ZERO);
        assert!(mid.azimuth_deg.abs() < 1e-9 || (mid.azimuth_deg - 360.0).abs() < 1e-9, "{mid:?}");
        assert!((mid.elevation_deg - 20.0).abs() < 1e-12);
        assert_eq!(path.at(-5.0, DVec3::ZERO).elevation_deg, 10.0);
        assert_eq!(path.at(50.0, DVec3::ZERO).elevation_deg, 30.0);
    }

    #[test]
    fn direction_is_unit_and_points_by_azimuth() {
        let d = SunPosition { azimuth_deg: 90.0, elevation_deg: 0.0 }.direction();
        assert!((d - DVec3::X).length() < 1e-12);
        let up = SunPosition { azimuth_deg: 12.0, elevation_deg: 90.0 }.direction();
        assert!((up - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn shifting_the_clock_moves_a_geographic_sun_by_real_time_and_keyframes_by_their_time() {
        let start = time::macros::datetime!(2026-06-21 06:00 UTC);
        let path = SunPath::Geographic { place: SunPlace::Fixed { lat_deg: 47.0, lon_deg: 8.0 }, start, time_scale: 60.0 };
        // Two sim seconds at ×60 plus an hour and 58 minutes: 08:00 UTC.
        let shifted = path.at_shifted(2.0, DVec3::ZERO, 118.0 * 60.0);
        let direct = solar_position(47.0, 8.0, time::macros::datetime!(2026-06-21 08:00 UTC));
        assert!((shifted.elevation_deg - direct.elevation_deg).abs() < 1e-9);
        assert_eq!(path.shift_range_s(), 43_200.0);
        let k = |t, el| SunKeyframe { t, azimuth_deg: 180.0, elevation_deg: el };
        let keys = SunPath::Keyframes(vec![k(0.0, 10.0), k(10.0, 30.0)]);
        assert!((keys.at_shifted(2.0, DVec3::ZERO, 3.0).elevation_deg - 20.0).abs() < 1e-12);
        assert_eq!(keys.shift_range_s(), 10.0);
    }

    #[test]
    fn a_sun_that_follows_the_camera_is_the_sun_of_the_ground_below_it() {
        // A terrain whose south-west corner is at 36.446° N, 84.414° W; a camera 100 km east
        // and 50 km north of it sees the sun of that place, not of the corner.
        let frame = GeoFrame::new(36.446, -84.414, glam::DVec2::ZERO, glam::DVec2::new(200_000.0, 200_000.0));
        let start = time::macros::datetime!(2026-06-21 22:30 UTC);
        let path = SunPath::Geographic { place: SunPlace::Camera(frame), start, time_scale: 1.0 };
        let camera = DVec3::new(100_000.0, 50_000.0, 900.0);
        let (lat, lon) = frame.to_geo(camera.truncate());
        let followed = path.at(0.0, camera);
        let there = solar_position(lat, lon, start);
        assert!((followed.elevation_deg - there.elevation_deg).abs() < 1e-12);
        assert!((followed.azimuth_deg - there.azimuth_deg).abs() < 1e-12);
        // 100 km east is about 1.1° of longitude, 4.5 minutes later in solar time: in the
        // evening the sun there stands lower than at the corner at the same instant.
        let corner = path.at(0.0, DVec3::ZERO);
        let drop = corner.elevation_deg - followed.elevation_deg;
        assert!((0.4..1.5).contains(&drop), "{drop}");
    }
}
