//! The extreme-case matrix, as scenario authors would write each case: the poles' midnight sun
//! and polar night, a day a second, the shortest timestep, coincident keyframes, straight up
//! and straight down, the narrowest and widest fields of view, terrain below sea level and
//! 300 km across, a one-sample heightmap, the densest forest on 89° slopes, the smallest and
//! tallest trees. Each is loaded from its text, built, and flown for a few frames at 64 × 36:
//! every pixel must be finite and lit (a NaN or an infinity reaches an 8-bit target as black,
//! and nothing in these scenes is black). A failing case writes its frame to
//! `target/tmp/extremes/`.

use std::path::{Path, PathBuf};
use sylva::app::fly::Flight;
use sylva::scenario::load_file;
use sylva::Scene;

const SIZE: (u32, u32) = (64, 36);

fn dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("extremes");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 16-bit heightmap of `w`×`h` samples from `f(x, y)` in [0, 1], saved as `name`.
fn heightmap(name: &str, w: u32, h: u32, f: impl Fn(u32, u32) -> f64) -> String {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| image::Luma([(f(x, y).clamp(0.0, 1.0) * 65535.0) as u16]));
    img.save(dir().join(name)).unwrap();
    name.to_owned()
}

/// One case's scenario: `fields` replace the defaults below by name.
struct Case {
    name: &'static str,
    terrain: String,
    sun: String,
    flythrough: String,
    render: &'static str,
    species: String,
    forest: &'static str,
}

impl Case {
    fn new(name: &'static str, ground: &str) -> Case {
        Case {
            name,
            terrain: format!("(heightmap: \"{ground}\", size_m: (4000, 4000), height_range_m: (0, 300))"),
            sun: "Keyframes([(t: 0, azimuth_deg: 200, elevation_deg: 35)])".into(),
            flythrough: "(duration_s: 2, keyframes: [(t: 0, position: (2000, 1200, 250), look: At((2000, 2000, 80))), (t: 2, position: (2100, 1300, 240), look: At((2000, 2000, 80)))])".into(),
            render: "(size: (64, 36), forest_distance_m: 800)",
            species: "[(name: \"fir\", height_m: 25, model: Procedural((crown: Conifer, branch_levels: 2, seed: 3)))]".into(),
            forest: "[(species: \"fir\", density_per_ha: 300, seed: 1)]",
        }
    }

    fn text(&self) -> String {
        format!(
            "(name: \"{}\", terrain: {}, sun: {}, flythrough: {}, render: {}, species: {}, forest: {}, lightfield: (views_n: 4, view_resolution: 32))",
            self.name, self.terrain, self.sun, self.flythrough, self.render, self.species, self.forest
        )
    }
}

fn cases() -> Vec<Case> {
    let hills = heightmap("hills.png", 65, 65, |x, y| 0.5 + 0.25 * ((x as f64 * 0.2).sin() + (y as f64 * 0.15).cos()) * 0.9);
    let mut v = Vec::new();
    for (name, lat) in [("midnight sun at the north pole", 90.0), ("polar night at the south pole", -90.0)] {
        let mut c = Case::new(name, &hills);
        c.sun = format!("Geographic(lat_deg: {lat}, lon_deg: 0, start_utc: \"2026-06-21T00:00:00Z\")");
        v.push(c);
    }
    let mut c = Case::new("a day a second", &hills);
    c.sun = "Geographic(lat_deg: 47, lon_deg: 8, start_utc: \"2026-03-20T00:00:00Z\", time_scale: 86400)".into();
    c.flythrough = c.flythrough.replace("(duration_s: 2,", "(duration_s: 2, dt_s: 0.25,");
    v.push(c);
    let mut c = Case::new("the shortest timestep", &hills);
    c.flythrough = c.flythrough.replace("(duration_s: 2,", "(duration_s: 0.002, dt_s: 0.0001,");
    v.push(c);
    for (name, look) in [("coincident keyframes looking straight up", "Angles(heading_deg: 0, pitch_deg: 90)"), ("coincident keyframes looking straight down", "Angles(heading_deg: 0, pitch_deg: -90)")] {
        let mut c = Case::new(name, &hills);
        c.flythrough = format!("(duration_s: 2, keyframes: [(t: 0, position: (2000, 2000, 260), look: {look}), (t: 1, position: (2000, 2000, 260), look: {look}), (t: 2, position: (2000, 2000, 260), look: {look})])");
        v.push(c);
    }
    for (name, fov) in [("a 1° field of view", 1.0), ("a 150° field of view", 150.0)] {
        let mut c = Case::new(name, &hills);
        c.render = if fov < 2.0 { "(size: (64, 36), forest_distance_m: 800, fov_y_deg: 1)" } else { "(size: (64, 36), forest_distance_m: 800, fov_y_deg: 150)" };
        v.push(c);
    }
    let mut c = Case::new("terrain below sea level, 300 km across on a 2.5 km grid", &heightmap("wide.png", 121, 121, |x, y| ((x + y) % 7) as f64 / 7.0));
    c.terrain = "(heightmap: \"wide.png\", size_m: (300000, 300000), height_range_m: (-420, -20))".into();
    c.flythrough = "(duration_s: 1, keyframes: [(t: 0, position: (150000, 140000, 300), look: Angles(heading_deg: 10, pitch_deg: -25)), (t: 1, position: (150300, 140300, 300), look: Angles(heading_deg: 10, pitch_deg: -25))])".into();
    v.push(c);
    let mut c = Case::new("a one-sample heightmap", &heightmap("one.png", 1, 1, |_, _| 0.4));
    c.flythrough = "(duration_s: 1, keyframes: [(t: 0, position: (2000, 1200, 250), look: Angles(heading_deg: 0, pitch_deg: -10))])".into();
    v.push(c);
    // A wall rising 3 km over 40 m: 89.2° everywhere.
    let mut c = Case::new("the densest forest on 89° slopes", &heightmap("wall.png", 33, 33, |x, _| f64::from(x) / 32.0));
    c.terrain = "(heightmap: \"wall.png\", size_m: (40, 40), height_range_m: (0, 3000))".into();
    c.flythrough = "(duration_s: 1, keyframes: [(t: 0, position: (-60, 20, 1500), look: At((20, 20, 1500)))])".into();
    c.render = "(size: (64, 36), forest_distance_m: 300)";
    c.forest = "[(species: \"fir\", density_per_ha: 10000, slope_deg: (89, 90), seed: 1)]";
    v.push(c);
    for (name, height) in [("trees 0.1 m tall", 0.1), ("trees 200 m tall", 200.0)] {
        let mut c = Case::new(name, &hills);
        c.species = format!("[(name: \"fir\", height_m: {height}, model: Procedural((crown: Conifer, branch_levels: 2, seed: 3)))]");
        if height < 1.0 {
            // Half a metre above flat ground, among them.
            c.flythrough = "(duration_s: 1, keyframes: [(t: 0, position: (2000, 1990, 0.5), look: Angles(heading_deg: 0, pitch_deg: -30))])".into();
            c.terrain = c.terrain.replace("height_range_m: (0, 300)", "height_range_m: (0, 0)");
            c.forest = "[(species: \"fir\", density_per_ha: 10000, seed: 1)]";
            c.render = "(size: (64, 36), forest_distance_m: 200)";
        } else {
            // Over the canopy: inside a stand this tall and dense, the neighbours' occlusion of
            // the sky, 1/(1 + d²/s²), falls below one 8-bit level near the ground (see the
            // README's "Holds on extreme cases").
            c.flythrough = "(duration_s: 2, keyframes: [(t: 0, position: (2000, 1200, 900), look: At((2000, 2000, 200))), (t: 2, position: (2100, 1300, 900), look: At((2000, 2000, 200)))])".into();
        }
        v.push(c);
    }
    v
}

#[test]
fn every_extreme_case_renders_finite_lit_pixels() {
    let ctx = sylva::gpu::create_headless(None).expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)");
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lightfields");
    let mut failures = Vec::new();
    let cases = cases();
    assert_eq!(cases.len(), 13);
    for case in &cases {
        let file = dir().join(format!("{}.ron", case.name.replace(' ', "_").replace('°', "deg")));
        std::fs::write(&file, case.text()).unwrap();
        let scenario = load_file(&file).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let scene = Scene::build(&scenario).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let lightfields: Vec<_> = scene.species.iter().map(|s| sylva::lightfield::cook(&ctx.device, &ctx.queue, &s.name, &s.model, scene.bake, Some(&cache)).0).collect();
        let mut flight = Flight::new(&ctx, &scene, &lightfields, SIZE, None, false);
        let last = scene.frame_count - 1;
        let mut trees = 0;
        for k in [0, last / 2, last] {
            let img = flight.settled_frame(k);
            if k == 0 {
                img.save(dir().join(format!("{}-frame0.png", file.file_stem().unwrap().to_string_lossy()))).unwrap();
            }
            trees = trees.max(flight.frame(k).record.trees_drawn);
            let black = img.pixels().filter(|p| p[0] == 0 && p[1] == 0 && p[2] == 0).count();
            if black > 0 {
                let png = dir().join(format!("{}-frame{k}-actual.png", file.file_stem().unwrap().to_string_lossy()));
                img.save(&png).unwrap();
                failures.push(format!("{} (frame {k} of {}): {black} black pixels; see {}", case.name, scene.frame_count, png.display()));
            }
        }
        eprintln!("{}: {} frames, {} trees drawn at most", case.name, scene.frame_count, trees);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
