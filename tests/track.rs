//! Recorded flight tracks as a test engineer uses them: `sylva track` writes the demo's
//! flythrough as a geographic CSV, `flythrough: Track(path: ...)` replays it, bad rows are
//! refused at their file, line and column, and a sun without a place follows the camera.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use sylva::scenario::load_file;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).current_dir(root()).output().expect("sylva runs")
}

fn tmp(name: &str) -> PathBuf {
    // Under cargo's own scratch folder, as the other tests' outputs: the system's temporary
    // folder kept one set of these per test run.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("track-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The demo with its keyframes replaced by `flythrough`, written into `dir` (the heightmap
/// named by its absolute path).
fn demo_with_flythrough(dir: &Path, flythrough: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/demo.ron")).unwrap();
    let (start, end) = (text.find("    flythrough: (").unwrap(), text.find("    render: (").unwrap());
    let heightmap = root().join("terrain/jacksboro_fault_dem.png");
    let text = format!("{}    flythrough: {flythrough},\n\n{}", &text[..start], &text[end..])
        .replace("../terrain/jacksboro_fault_dem.png", heightmap.to_str().unwrap());
    let path = dir.join("replay.ron");
    std::fs::write(&path, text).unwrap();
    path
}

/// `sylva track` writes the demo's flythrough at 10 Hz, in latitude and longitude.
fn demo_track(dir: &Path) -> PathBuf {
    let csv = dir.join("demo.csv");
    let o = sylva(&["track", "scenarios/demo.ron", "--csv", csv.to_str().unwrap(), "--rate-hz", "10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("wrote 201 rows at 10 Hz (latitude, longitude and altitude)"));
    csv
}

/// Resampled at 60 Hz, a track of the demo's spline taken at 10 Hz stays within 5 cm and
/// 0.002° of it: the spline through the rows is the demo's own to O(h³).
#[test]
fn a_track_written_from_the_demo_keyframes_flies_the_demo_poses() {
    let dir = tmp("poses");
    demo_track(&dir);
    let replay = demo_with_flythrough(&dir, "Track(path: \"demo.csv\", dt_s: 0.016666666666666666)");
    let keyed = sylva::Scene::build(&load_file(&root().join("scenarios/demo.ron")).unwrap()).unwrap();
    let tracked = sylva::Scene::build(&load_file(&replay).unwrap()).unwrap();
    assert_eq!((keyed.frame_count, tracked.frame_count), (1201, 1201));
    let (mut metres, mut degrees) = (0.0_f64, 0.0_f64);
    for k in 0..keyed.frame_count {
        let (a, b) = (keyed.frame_input(k), tracked.frame_input(k));
        metres = metres.max((a.camera.position - b.camera.position).length());
        let turn = |x: f64, y: f64| ((x - y + 180.0).rem_euclid(360.0) - 180.0).abs();
        degrees = degrees.max(turn(a.camera.heading_deg, b.camera.heading_deg)).max((a.camera.pitch_deg - b.camera.pitch_deg).abs()).max((a.camera.roll_deg - b.camera.roll_deg).abs());
        assert_eq!(a.sun, b.sun, "frame {k}: the demo's sun is fixed in place");
    }
    eprintln!("track against keyframes over 1201 frames: {metres:.4} m, {degrees:.5}°");
    assert!(metres < 0.05 && degrees < 0.002, "{metres} m, {degrees}°");
}

fn frame_png(dir: &Path, k: u64) -> image::RgbaImage {
    let name = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).find(|p| {
        p.extension().is_some_and(|e| e == "png") && p.file_stem().unwrap().to_string_lossy().ends_with(&format!("{k:05}"))
    });
    image::open(name.unwrap_or_else(|| panic!("frame {k} in {}", dir.display()))).unwrap().to_rgba8()
}

/// The same frames rendered from the keyframes and from the track agree within 2 of 255
/// levels in all but 0.2 % of the pixels, at a PSNR of 50 dB or more: the poses differ by
/// centimetres, and the few pixels beyond are a tree's edge or dither step that the shift
/// tipped to the other side.
#[test]
fn a_track_written_from_the_demo_keyframes_renders_the_demo_frames() {
    let dir = tmp("frames");
    demo_track(&dir);
    let replay = demo_with_flythrough(&dir, "Track(path: \"demo.csv\", dt_s: 0.016666666666666666)");
    let cache = dir.join("cache");
    let fly = |scenario: &str, out: &Path| {
        let o = sylva(&["fly", scenario, "--frames", "597..600", "--size", "160x90", "--cache", cache.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (keyed, tracked) = (dir.join("keyed"), dir.join("tracked"));
    fly("scenarios/demo.ron", &keyed);
    fly(replay.to_str().unwrap(), &tracked);
    for k in 597..600 {
        let (a, b) = (frame_png(&keyed, k), frame_png(&tracked, k));
        let diffs: Vec<u8> = a.pixels().zip(b.pixels()).map(|(p, q)| (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap()).collect();
        let worst = *diffs.iter().max().unwrap();
        let beyond = diffs.iter().filter(|&&d| d > 2).count() as f64 / diffs.len() as f64;
        let mse = a.pixels().zip(b.pixels()).map(|(p, q)| (0..3).map(|c| (f64::from(p[c]) - f64::from(q[c])).powi(2)).sum::<f64>()).sum::<f64>() / (3 * diffs.len()) as f64;
        let psnr = 10.0 * (255.0_f64.powi(2) / mse.max(1e-12)).log10();
        eprintln!("frame {k}: worst {worst} levels, {:.3} % of pixels beyond 2, PSNR {psnr:.1} dB", 100.0 * beyond);
        assert!(beyond <= 0.002 && psnr >= 50.0, "frame {k}: worst {worst}, {beyond} beyond 2 levels, {psnr} dB");
    }
}

/// A bad row stops `check` with exit 2 at the track's file, line and column, naming the
/// column; the scenario's own place is named too.
#[test]
fn bad_tracks_exit_2_at_their_line_and_column() {
    let dir = tmp("bad");
    let head = "t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg,roll_deg\n0,36.6,-84.3,900,150,-10,0\n";
    let cases = [
        ("nan", format!("{head}0.1,NaN,-84.3,900,150,-10,0\n"), "nan.csv:3:5: column `lat_deg`", "finite"),
        ("backwards", format!("{head}0.1,36.6,-84.3,900,150,-10,0\n0.05,36.6,-84.3,900,150,-10,0\n"), "backwards.csv:4:1: column `t_s`", "backwards"),
        ("duplicate", format!("{head}0,36.6,-84.3,900,150,-10,0\n"), "duplicate.csv:3:1: column `t_s`", "repeats"),
        ("gap", format!("{head}3.5,36.6,-84.3,900,150,-10,0\n"), "gap.csv:3:1: column `t_s`", "gap of 3.500 s"),
        ("short", format!("{head}0.1,36.6,-84.3\n"), "short.csv:3:", "values, but the header names 7"),
    ];
    for (name, csv, at, says) in cases {
        std::fs::write(dir.join(format!("{name}.csv")), csv).unwrap();
        let scenario = demo_with_flythrough(&dir, &format!("Track(path: \"{name}.csv\")"));
        let o = sylva(&["check", scenario.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(at) && err.contains(says), "{name}: expected {at:?} and {says:?} in {err}");
        assert!(err.contains("replay.ron") && err.contains("flythrough.path"), "{name}: {err}");
    }
    let missing = demo_with_flythrough(&dir, "Track(path: \"absent.csv\")");
    let o = sylva(&["check", missing.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("field `flythrough.path`") && err.contains("absent.csv not found"), "{err}");
    let both = demo_with_flythrough(&dir, "Track(path: \"nan.csv\", keyframes: [(t: 0, position: (0, 0, 900), look: Angles(heading_deg: 0, pitch_deg: 0))])");
    let err = String::from_utf8_lossy(&sylva(&["check", both.to_str().unwrap()]).stderr).into_owned();
    assert!(err.contains("not both"), "{err}");
}

/// scenarios/track.ron replays a 1 Hz log with its sun left without a place: every frame's sun
/// is NOAA's sun at the camera's own latitude and longitude.
#[test]
fn the_track_scenario_replays_its_log_under_the_sun_of_the_camera_s_place() {
    let scenario = load_file(&root().join("scenarios/track.ron")).unwrap();
    let scene = sylva::Scene::build(&scenario).unwrap();
    let geo = sylva::geo::GeoFrame::of_terrain(&scenario.terrain).unwrap();
    let sylva::scenario::SunDesc::Geographic { lat_deg: None, lon_deg: None, start_utc, time_scale } = scenario.sun else {
        panic!("the track scenario's sun follows the camera");
    };
    let (first, last) = (scene.frame_input(0), scene.frame_input(scene.frame_count - 1));
    assert!((first.camera.position - last.camera.position).length() > 5_000.0, "the log flies somewhere");
    for k in (0..scene.frame_count).step_by(97) {
        let input = scene.frame_input(k);
        let (lat, lon) = geo.to_geo(input.camera.position.truncate());
        let utc = start_utc + time::Duration::seconds_f64(input.sim_time_s * time_scale);
        assert_eq!(input.sun, sylva::sun::solar_position(lat, lon, utc), "frame {k}");
    }
    let o = sylva(&["check", "scenarios/track.ron"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("rows of track") && text.contains("where the camera is"), "{text}");
}
