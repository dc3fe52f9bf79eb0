//! Geo-referencing: latitude and longitude on the WGS 84 ellipsoid ↔ the world's metric frame.
//!
//! A scenario with `terrain.geo` places its heightmap's south-west corner on the Earth. The
//! DEMs sylva draws (USGS 1- and 3-arc-second tiles, SRTM) are regular grids in latitude and
//! longitude, so the map between degrees and metres is linear: the heightmap's own sampling.
//! Its two scales are the lengths of a degree of latitude and of longitude at the terrain's
//! middle latitude, from the ellipsoid's meridional and prime-vertical radii. Over a 30 km
//! tile at 36° N the scale of longitude changes by 0.4 % from edge to edge; the middle
//! latitude halves that error at the edges.

use crate::scenario::TerrainDesc;
use glam::DVec2;

/// WGS 84 semi-major axis, metres.
const WGS84_A_M: f64 = 6_378_137.0;
/// WGS 84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// Metres per degree of latitude and of longitude at latitude `lat_deg`.
pub fn metres_per_degree(lat_deg: f64) -> DVec2 {
    let phi = lat_deg.to_radians();
    let w = 1.0 - WGS84_E2 * phi.sin().powi(2);
    let meridional = WGS84_A_M * (1.0 - WGS84_E2) / w.powf(1.5);
    let prime_vertical = WGS84_A_M / w.sqrt();
    let per_radian = DVec2::new(prime_vertical * phi.cos(), meridional);
    // (east, north) per degree; the east scale never reaches zero so that the inverse exists
    // even for a terrain whose middle sits on a pole.
    DVec2::new(per_radian.x.max(1e-3), per_radian.y) * std::f64::consts::PI / 180.0
}

/// Where the world's metric frame lies on the Earth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoFrame {
    /// Latitude and longitude of the reference point, degrees (y, x order: north, east).
    reference_deg: DVec2,
    /// World position of the reference point, metres.
    reference_m: DVec2,
    /// Metres per degree (east, north).
    scale: DVec2,
}

impl GeoFrame {
    /// The frame that puts world point `corner_m` (the heightmap's south-west corner) at
    /// `(lat_deg, lon_deg)`, for a heightmap `size_m` metres wide and high.
    pub fn new(lat_deg: f64, lon_deg: f64, corner_m: DVec2, size_m: DVec2) -> Self {
        // The middle latitude depends on the scale it is measured with: two fixed-point steps
        // bring it within a millimetre for any tile a heightmap may hold.
        let mut mid = lat_deg;
        for _ in 0..3 {
            mid = (lat_deg + 0.5 * size_m.y / metres_per_degree(mid).y).clamp(-90.0, 90.0);
        }
        GeoFrame { reference_deg: DVec2::new(lon_deg, lat_deg), reference_m: corner_m, scale: metres_per_degree(mid) }
    }

    /// The frame of a scenario's terrain, if it is geo-referenced.
    pub fn of_terrain(terrain: &TerrainDesc) -> Option<Self> {
        terrain.geo.map(|g| {
            Self::new(g.lat_deg, g.lon_deg, DVec2::from(terrain.origin_m), DVec2::from(terrain.size_m))
        })
    }

    /// World (x east, y north) metres of a latitude and longitude. Longitudes are taken on the
    /// short way round from the reference, so a terrain across the antimeridian works.
    pub fn to_world(&self, lat_deg: f64, lon_deg: f64) -> DVec2 {
        let dlon = (lon_deg - self.reference_deg.x + 180.0).rem_euclid(360.0) - 180.0;
        let dlat = lat_deg - self.reference_deg.y;
        self.reference_m + DVec2::new(dlon, dlat) * self.scale
    }

    /// Latitude and longitude, degrees, of a world point; the latitude is held within
    /// [−90, 90] and the longitude wrapped into [−180, 180).
    pub fn to_geo(&self, world_m: DVec2) -> (f64, f64) {
        let d = (world_m - self.reference_m) / self.scale;
        let lat = (self.reference_deg.y + d.y).clamp(-90.0, 90.0);
        let lon = (self.reference_deg.x + d.x + 180.0).rem_euclid(360.0) - 180.0;
        (lat, lon)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_degree_has_its_published_lengths() {
        // NGA's tables for WGS 84: 110,574 m and 111,320 m of latitude at 0°, 111,694 m at
        // 90°; 111,320 m of longitude at the equator, 78,847 m at 45°.
        let eq = metres_per_degree(0.0);
        assert!((eq.y - 110_574.3).abs() < 1.0, "{eq}");
        assert!((eq.x - 111_319.5).abs() < 1.0, "{eq}");
        let mid = metres_per_degree(45.0);
        assert!((mid.x - 78_846.8).abs() < 1.0, "{mid}");
        assert!((metres_per_degree(90.0).y - 111_693.9).abs() < 1.0);
    }

    #[test]
    fn the_jacksboro_dem_extent_gives_its_size_in_metres() {
        // terrain/README.md: longitudes −84.414 … −84.078, latitudes 36.446 … 36.733. On WGS 84
        // that is 30,068 m × 31,848 m; the demo stretches it over 30,030 m × 31,840 m, sizes
        // worked out on a sphere, 0.13 % and 0.03 % short.
        let f = GeoFrame::new(36.446, -84.414, DVec2::ZERO, DVec2::new(30_030.0, 31_840.0));
        let ne = f.to_world(36.733, -84.078);
        assert!((ne.x - 30_068.0).abs() < 1.0, "{ne}");
        assert!((ne.y - 31_848.4).abs() < 1.0, "{ne}");
        assert_eq!(f.to_world(36.446, -84.414), DVec2::ZERO);
    }

    #[test]
    fn world_and_geo_round_trip_far_from_the_origin_and_over_the_antimeridian() {
        let f = GeoFrame::new(-17.2, 179.9, DVec2::new(2.0e5, -3.0e5), DVec2::new(40_000.0, 40_000.0));
        for p in [DVec2::new(2.0e5, -3.0e5), DVec2::new(2.35e5, -2.7e5), DVec2::new(1.9e5, -3.1e5)] {
            let (lat, lon) = f.to_geo(p);
            assert!((-180.0..180.0).contains(&lon));
            assert!((f.to_world(lat, lon) - p).length() < 1e-6, "{p}");
        }
        // 0.2° east of 179.9° E is 179.9° W, 0.2° of longitude east of the corner.
        let east = f.to_world(-17.2, -179.9);
        assert!((east.x - 2.0e5 - 0.2 * metres_per_degree(-17.2).x).abs() < 50.0, "{east}");
    }
}
