//! Recorded flight tracks: a CSV flight log → camera keyframes.
//!
//! A track is a header line naming its columns, then one row per sample:
//!
//! ```text
//! t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg,roll_deg
//! 0.0,36.7005,-84.2967,950.0,150.0,-12.0,0.0
//! ```
//!
//! Positions are latitude, longitude and altitude above the datum (`lat_deg`, `lon_deg`,
//! `alt_m`, which need `terrain.geo`), or world metres (`x_m`, `y_m`, `z_m`). `roll_deg` may be
//! left out (0); other columns, such as a log's airspeed, are ignored. Lines starting with `#`
//! and blank lines are skipped. Rows at any rate become keyframes, and the camera's spline
//! resamples them at the fixed timestep like any keyframes. A row that is not finite, a time
//! that repeats or goes back, and a gap longer than `max_gap_s` are refused: a spline across a
//! hole in a log would invent a flight that never happened.

use super::check::{in_range, TIME_LIMIT_S, WORLD_LIMIT_M};
use super::{CameraKeyframe, Look};
use crate::geo::GeoFrame;

/// Track files larger than this are refused before they are read (a million rows of a log
/// with a few extra columns).
pub const MAX_TRACK_BYTES: u64 = 128 << 20;
/// Most rows a track may have: a million, 4.6 hours at 60 Hz (each costs about 130 bytes as a
/// keyframe and in the camera path).
pub const MAX_TRACK_ROWS: usize = 1_000_000;

/// Most columns a track's header may name (a flight recorder's log has a few dozen).
pub const MAX_TRACK_COLUMNS: usize = 64;

/// What is wrong with a track, and where: 1-based line and column of the file, and the column's
/// name.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackError {
    /// 1-based line of the file.
    pub line: usize,
    /// 1-based column (character) where the offending value starts.
    pub col: usize,
    /// The CSV column's name, or `header`.
    pub column: String,
    /// What is wrong, and what is allowed.
    pub message: String,
}

/// The columns a track's header names, by index into a row.
struct Columns {
    t: usize,
    /// (x, y, z) or (lat, lon, alt).
    position: [usize; 3],
    geographic: bool,
    heading: usize,
    pitch: usize,
    roll: Option<usize>,
    names: Vec<String>,
}

impl Columns {
    fn from_header(line: usize, header: &str) -> Result<Self, TrackError> {
        let err = |message: String| TrackError { line, col: 1, column: "header".into(), message };
        let count = header.split(',').count();
        if count > MAX_TRACK_COLUMNS {
            return Err(err(format!("{count} columns, more than the {MAX_TRACK_COLUMNS} a track may have")));
        }
        let names: Vec<String> = header.split(',').map(|n| n.trim().to_ascii_lowercase()).collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(err(format!("column {n:?} is named twice")));
            }
        }
        let find = |n: &str| names.iter().position(|c| c == n);
        let geo = [find("lat_deg"), find("lon_deg"), find("alt_m")];
        let metric = [find("x_m"), find("y_m"), find("z_m")];
        let (position, geographic) = match (geo.iter().any(Option::is_some), metric.iter().any(Option::is_some)) {
            (true, true) => return Err(err("give positions as lat_deg, lon_deg, alt_m or as x_m, y_m, z_m, not both".into())),
            (true, false) => (geo, true),
            (false, true) => (metric, false),
            (false, false) => return Err(err(format!("no position columns: expected lat_deg, lon_deg, alt_m or x_m, y_m, z_m; the header names {names:?}"))),
        };
        let required = |k: Option<usize>, n: &str| k.ok_or_else(|| err(format!("missing column {n:?}; the header names {names:?}")));
        let axes = if geographic { ["lat_deg", "lon_deg", "alt_m"] } else { ["x_m", "y_m", "z_m"] };
        Ok(Columns {
            t: required(find("t_s"), "t_s")?,
            position: [required(position[0], axes[0])?, required(position[1], axes[1])?, required(position[2], axes[2])?],
            geographic,
            heading: required(find("heading_deg"), "heading_deg")?,
            pitch: required(find("pitch_deg"), "pitch_deg")?,
            roll: find("roll_deg"),
            names,
        })
    }
}

/// One row's fields with the column each starts at.
fn split_row(text: &str) -> Vec<(usize, &str)> {
    let mut col = 1;
    text.split(',')
        .map(|field| {
            let start = col + field.chars().count() - field.trim_start().chars().count();
            col += field.chars().count() + 1;
            (start, field.trim())
        })
        .collect()
}

/// Parses a track into keyframes. `geo` places latitude and longitude in the world (needed
/// when the track gives them); `max_gap_s` is the longest time allowed between rows.
pub fn parse(text: &str, geo: Option<&GeoFrame>, max_gap_s: f64) -> Result<Vec<CameraKeyframe>, TrackError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).filter(|(_, l)| {
        let l = l.trim();
        !l.is_empty() && !l.starts_with('#')
    });
    let Some((header_line, header)) = lines.next() else {
        return Err(TrackError { line: 1, col: 1, column: "header".into(), message: "the track is empty: expected a header such as t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg,roll_deg".into() });
    };
    let columns = Columns::from_header(header_line, header)?;
    let geo = match (columns.geographic, geo) {
        (true, None) => return Err(TrackError { line: header_line, col: 1, column: "header".into(), message: "latitude and longitude need terrain.geo, the heightmap's place on the Earth".into() }),
        (true, Some(g)) => Some(g),
        (false, _) => None,
    };
    let mut keys: Vec<CameraKeyframe> = Vec::new();
    for (line, text) in lines {
        if keys.len() == MAX_TRACK_ROWS {
            return Err(TrackError { line, col: 1, column: "t_s".into(), message: format!("at most {MAX_TRACK_ROWS} rows") });
        }
        let fields = split_row(text);
        if fields.len() != columns.names.len() {
            let col = fields.last().map_or(1, |f| f.0);
            return Err(TrackError { line, col, column: "row".into(), message: format!("{} values, but the header names {} columns", fields.len(), columns.names.len()) });
        }
        let value = |k: usize, lo: f64, hi: f64| {
            let (col, raw) = fields[k];
            let err = |message: String| TrackError { line, col, column: columns.names[k].clone(), message };
            let v: f64 = raw.parse().map_err(|_| err(format!("expected a number, got {raw:?}")))?;
            in_range(v, lo, hi, false, &columns.names[k]).map_err(err)
        };
        let t = value(columns.t, 0.0, TIME_LIMIT_S)?;
        let [a, b, c] = columns.position;
        let position = match geo {
            Some(g) => {
                let (lat, lon) = (value(a, -90.0, 90.0)?, value(b, -180.0, 180.0)?);
                let xy = g.to_world(lat, lon);
                (xy.x, xy.y, value(c, -WORLD_LIMIT_M, WORLD_LIMIT_M)?)
            }
            None => (value(a, -WORLD_LIMIT_M, WORLD_LIMIT_M)?, value(b, -WORLD_LIMIT_M, WORLD_LIMIT_M)?, value(c, -WORLD_LIMIT_M, WORLD_LIMIT_M)?),
        };
        let look = Look::Angles {
            heading_deg: value(columns.heading, -360.0, 360.0)?,
            pitch_deg: value(columns.pitch, -90.0, 90.0)?,
            roll_deg: columns.roll.map(|k| value(k, -360.0, 360.0)).transpose()?.unwrap_or(0.0),
        };
        if let Some(prev) = keys.last() {
            let (col, _) = fields[columns.t];
            let err = |message: String| TrackError { line, col, column: "t_s".into(), message };
            if t == prev.t {
                return Err(err(format!("time {t} s repeats the row before")));
            }
            if t < prev.t {
                return Err(err(format!("time goes backwards: {t} s after {} s", prev.t)));
            }
            if t - prev.t > max_gap_s {
                return Err(err(format!("a gap of {:.3} s after {} s, longer than max_gap_s ({max_gap_s} s)", t - prev.t, prev.t)));
            }
        }
        keys.push(CameraKeyframe { t, position, look });
    }
    if keys.is_empty() {
        return Err(TrackError { line: header_line, col: 1, column: "header".into(), message: "the track has a header but no rows".into() });
    }
    Ok(keys)
}

/// Writes keyframes as a track that [`parse`] reads back: latitude, longitude and altitude
/// through `geo`, else world metres. Angles of `Look::At` keyframes are written as the
/// direction they look along.
pub fn write(keys: &[CameraKeyframe], geo: Option<&GeoFrame>) -> String {
    use std::fmt::Write;
    let mut out = String::from(if geo.is_some() {
        "t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg,roll_deg\n"
    } else {
        "t_s,x_m,y_m,z_m,heading_deg,pitch_deg,roll_deg\n"
    });
    for k in keys {
        let (x, y, z) = k.position;
        let (heading, pitch, roll) = k.look.angles_from(k.position);
        // Nine decimals of a degree are 0.1 mm; metres to 0.1 mm as well.
        let _ = match geo {
            Some(g) => {
                let (lat, lon) = g.to_geo(glam::DVec2::new(x, y));
                writeln!(out, "{},{lat:.9},{lon:.9},{z:.4},{heading:.6},{pitch:.6},{roll:.6}", k.t)
            }
            None => writeln!(out, "{},{x:.4},{y:.4},{z:.4},{heading:.6},{pitch:.6},{roll:.6}", k.t),
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn geo() -> GeoFrame {
        GeoFrame::new(36.446, -84.414, DVec2::ZERO, DVec2::new(30_030.0, 31_840.0))
    }

    fn err(text: &str) -> TrackError {
        parse(text, Some(&geo()), 2.0).unwrap_err()
    }

    #[test]
    fn geographic_rows_become_world_keyframes() {
        let text = "# logged at 1 Hz\nt_s, lat_deg, lon_deg, alt_m, heading_deg, pitch_deg, roll_deg, ias_kt\n\n0,36.446,-84.414,950,150,-12,0,120\n1.0,36.733,-84.078,940,151,-12,2,121\n";
        let keys = parse(text, Some(&geo()), 2.0).unwrap();
        assert_eq!(keys.len(), 2);
        assert_eq!(keys[0].position, (0.0, 0.0, 950.0));
        let ne = keys[1].position;
        // The DEM's far corner: 30,068 m × 31,848 m on WGS 84 (see geo.rs).
        assert!((ne.0 - 30_068.0).abs() < 1.0 && (ne.1 - 31_848.4).abs() < 1.0, "{ne:?}");
        assert_eq!(keys[1].look, Look::Angles { heading_deg: 151.0, pitch_deg: -12.0, roll_deg: 2.0 });
    }

    #[test]
    fn metric_rows_need_no_geo_and_roll_may_be_left_out() {
        let keys = parse("pitch_deg,heading_deg,t_s,x_m,y_m,z_m\n-5,90,0.5,10,20,30\n", None, 2.0).unwrap();
        assert_eq!(keys[0].t, 0.5);
        assert_eq!(keys[0].position, (10.0, 20.0, 30.0));
        assert_eq!(keys[0].look, Look::Angles { heading_deg: 90.0, pitch_deg: -5.0, roll_deg: 0.0 });
    }

    #[test]
    fn bad_rows_are_refused_at_their_line_column_and_field() {
        let head = "t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg\n0,36.5,-84.3,900,0,0\n";
        let e = err(&format!("{head}1,NaN,-84.3,900,0,0\n"));
        assert_eq!((e.line, e.col, e.column.as_str()), (3, 3, "lat_deg"), "{e:?}");
        assert!(e.message.contains("finite"), "{}", e.message);
        let e = err(&format!("{head}0,36.5,-84.3,900,0,0\n"));
        assert_eq!((e.line, e.column.as_str()), (3, "t_s"));
        assert!(e.message.contains("repeats"), "{}", e.message);
        let e = err(&format!("{head}1,36.5,-84.3,900,0,0\n0.5,36.5,-84.3,900,0,0\n"));
        assert_eq!(e.line, 4);
        assert!(e.message.contains("backwards"), "{}", e.message);
        let e = err(&format!("{head}\n# a lost link\n7.5,36.5,-84.3,900,0,0\n"));
        assert_eq!((e.line, e.col), (5, 1));
        assert!(e.message.contains("gap of 7.500 s"), "{}", e.message);
        let e = err(&format!("{head}1,36.5,-84.3,900,0\n"));
        assert_eq!((e.line, e.column.as_str()), (3, "row"));
        let e = err(&format!("{head}1,36.5,-84.3,900,0,9x\n"));
        assert_eq!((e.line, e.col, e.column.as_str()), (3, 20, "pitch_deg"));
        let e = err(&format!("{head}1,36.5,-84.3,900,0,91\n"));
        assert!(e.message.contains("[-90, 90]"), "{}", e.message);
    }

    #[test]
    fn a_written_track_reads_back_to_a_tenth_of_a_millimetre() {
        let keys = vec![
            CameraKeyframe { t: 0.0, position: (100.0, 200.0, 900.0), look: Look::Angles { heading_deg: 350.0, pitch_deg: -10.0, roll_deg: 3.0 } },
            CameraKeyframe { t: 0.25, position: (29_000.0, 31_000.0, 880.0), look: Look::At((29_000.0, 32_000.0, 880.0)) },
        ];
        for geo in [Some(geo()), None] {
            let back = parse(&write(&keys, geo.as_ref()), geo.as_ref(), 2.0).unwrap();
            for (a, b) in keys.iter().zip(&back) {
                assert_eq!(a.t, b.t);
                let d = (a.position.0 - b.position.0).hypot(a.position.1 - b.position.1);
                assert!(d < 2e-4 && (a.position.2 - b.position.2).abs() < 1e-4, "{d}");
            }
            assert_eq!(back[1].look, Look::Angles { heading_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 });
        }
    }

    #[test]
    fn bad_headers_are_refused() {
        assert!(err("").message.contains("empty"));
        assert!(err("t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg\n").message.contains("no rows"));
        assert!(err("t_s,lat_deg,lon_deg,alt_m,heading_deg\n").message.contains("pitch_deg"));
        assert!(err("t_s,x_m,y_m,z_m,lat_deg,heading_deg,pitch_deg\n").message.contains("not both"));
        assert!(err("t_s,t_s,x_m,y_m,z_m,heading_deg,pitch_deg\n").message.contains("twice"));
        assert!(err(&",".repeat(100_000)).message.contains("more than the 64"));
        let no_geo = parse("t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg\n0,1,2,3,4,5\n", None, 2.0).unwrap_err();
        assert!(no_geo.message.contains("terrain.geo"), "{}", no_geo.message);
    }
}
