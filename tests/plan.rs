//! `sylva plan` against what `sylva fly` then builds and runs: each case checks what the plan
//! says and that `budget.json` shows the same resources built (`resources.pipelines`,
//! `resources.light_fields`) and the same passes run in each frame (`passes_ms`).

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("plan-cache")
}

/// The grove with `edits` (text replaced), written beside it so that its paths resolve.
fn grove(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join("scenarios/grove.ron")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: {from:?} not in the grove");
        text = text.replace(from, to);
    }
    let path = root().join("scenarios").join(format!(".plan-{name}.ron"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `sylva plan`'s text, then `sylva fly`'s budget.json, for `frames` frames at 128×72, in an
/// output folder named after `case` (tests run at once: each needs its own).
fn plan_and_fly(case: &str, scenario: &Path, frames: u32, extra: &[&str]) -> (String, serde_json::Value) {
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).args(extra).arg("--cache").arg(cache()).current_dir(root()).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let s = scenario.to_str().unwrap();
    let plan = run(&["plan", s, "--size", "128x72"]);
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("plan-{case}"));
    let _ = std::fs::remove_dir_all(&out);
    run(&["fly", s, "--frames", &frames.to_string(), "--size", "128x72", "--no-png", "--out", out.to_str().unwrap()]);
    let budget = serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap();
    (plan, budget)
}

/// The plan's pipeline names, from its `pipelines` line.
fn planned_pipelines(plan: &str) -> Vec<String> {
    let line = plan.lines().find_map(|l| l.trim().strip_prefix("pipelines")).expect("a pipelines line");
    line.split_once(':').unwrap().1.split(',').map(|p| p.trim().to_owned()).collect()
}

fn built_pipelines(budget: &serde_json::Value) -> Vec<String> {
    budget["resources"]["pipelines"].as_array().unwrap().iter().map(|p| p.as_str().unwrap().to_owned()).collect()
}

/// Frames of budget.json that ran `pass`.
fn frames_running(budget: &serde_json::Value, pass: &str) -> Vec<u64> {
    budget["frames"].as_array().unwrap().iter().filter(|f| f["passes_ms"].get(pass).is_some()).map(|f| f["index"].as_u64().unwrap()).collect()
}

#[test]
fn the_grove_builds_what_its_plan_lists() {
    let (plan, budget) = plan_and_fly("grove", &root().join("scenarios/grove.ron"), 2, &[]);
    assert!(plan.contains("passes       shadow → shadow_far → terrain → terrain_shade → forest → forest_light → sky"), "{plan}");
    assert_eq!(planned_pipelines(&plan), built_pipelines(&budget), "{plan}");
    let species: Vec<&str> = budget["resources"]["light_fields"].as_array().unwrap().iter().map(|l| l["species"].as_str().unwrap()).collect();
    assert_eq!(species, ["spruce", "oak", "bunny"]);
    assert!(plan.contains("light fields 3: spruce"), "{plan}");
    assert_eq!(frames_running(&budget, "forest"), [0, 1]);
}

#[test]
fn a_species_no_tree_uses_gets_no_light_field() {
    let scenario = grove("unused", &[("    trees: [", "    trees: [\n        // birch: declared, never planted.")]);
    let text = std::fs::read_to_string(&scenario).unwrap().replace(
        "    species: [\n",
        "    species: [\n        (name: \"birch\", height_m: 12.0, model: Procedural((crown: Broadleaf, seed: 5))),\n",
    );
    std::fs::write(&scenario, text).unwrap();
    let (plan, budget) = plan_and_fly("unused", &scenario, 1, &[]);
    std::fs::remove_file(&scenario).ok();
    assert!(plan.contains("light fields 3: birch none, no tree uses it; spruce"), "{plan}");
    let species: Vec<&str> = budget["resources"]["light_fields"].as_array().unwrap().iter().map(|l| l["species"].as_str().unwrap()).collect();
    assert_eq!(species, ["spruce", "oak", "bunny"]);
    // No geometry pipeline for the species without a light field: it has no tree to draw.
    assert_eq!(planned_pipelines(&plan), built_pipelines(&budget), "{plan}");
}

#[test]
fn with_the_sun_down_no_shadow_pass_runs() {
    let scenario = grove("sun-down", &[("elevation_deg: 40.0", "elevation_deg: -8.0")]);
    let (plan, budget) = plan_and_fly("sun-down", &scenario, 3, &[]);
    std::fs::remove_file(&scenario).ok();
    assert!(plan.contains("0..241     skipped: shadow passes (the sun is below the horizon)"), "{plan}");
    assert!(frames_running(&budget, "shadow").is_empty() && frames_running(&budget, "shadow_far").is_empty());
    assert_eq!(frames_running(&budget, "forest"), [0, 1, 2]);
}

#[test]
fn billboards_alone_compile_no_reconstruction_pipeline() {
    let (plan, budget) = plan_and_fly("billboard", &root().join("scenarios/grove.ron"), 1, &["--trees", "billboard"]);
    let planned = planned_pipelines(&plan);
    assert_eq!(planned, built_pipelines(&budget), "{plan}");
    for costly in ["raycast", "hybrid", "iterative", "geometry"] {
        assert!(!planned.iter().any(|p| p.contains(costly)), "{costly} in {planned:?}");
    }
    assert!(planned.contains(&"forest billboard all".to_owned()), "{planned:?}");
}

#[test]
fn without_trees_there_is_no_forest_pass_no_bake_and_no_forest_pipeline() {
    // A grove without its trees: the species stay declared, nothing uses them.
    let scenario = grove("bare", &[]);
    let text = std::fs::read_to_string(&scenario).unwrap();
    let (head, tail) = text.split_once("    trees: [").unwrap();
    std::fs::write(&scenario, format!("{head}    lightfield:{}", tail.split_once("    lightfield:").unwrap().1)).unwrap();
    let (plan, budget) = plan_and_fly("bare", &scenario, 2, &[]);
    std::fs::remove_file(&scenario).ok();
    assert!(plan.contains("passes       terrain → terrain_shade → sky") && plan.contains("light fields none"), "{plan}");
    let built = built_pipelines(&budget);
    assert_eq!(planned_pipelines(&plan), built);
    assert!(!built.iter().any(|p| p.starts_with("forest")), "{built:?}");
    assert!(budget["resources"]["light_fields"].as_array().unwrap().is_empty());
    assert!(frames_running(&budget, "forest").is_empty() && frames_running(&budget, "shadow").is_empty());
}

#[test]
fn a_frame_with_no_tree_in_view_skips_the_forest_pass() {
    // The camera looks up and away from the grove: after the first frame (which warms the
    // forest's pipelines up), no tree is in view.
    let scenario = grove(
        "sky",
        &[
            ("look: At((1000.0, 1000.0, 108.0))),\n            (t: 4.0", "look: Angles(heading_deg: 180.0, pitch_deg: 60.0)),\n            (t: 4.0"),
            ("(t: 4.0, position: (1045.0, 950.0, 112.0), look: At((1000.0, 1000.0, 108.0)))", "(t: 4.0, position: (1045.0, 950.0, 112.0), look: Angles(heading_deg: 180.0, pitch_deg: 60.0))"),
        ],
    );
    let (plan, budget) = plan_and_fly("sky", &scenario, 4, &[]);
    std::fs::remove_file(&scenario).ok();
    assert!(plan.contains("0..1       every pass") && plan.contains("1..241     skipped: forest passes (no tree in view)"), "{plan}");
    assert_eq!(frames_running(&budget, "forest"), [0]);
    assert_eq!(frames_running(&budget, "shadow").first(), Some(&0));
}

/// `--trees geometry` bakes nothing: the plan says so, the run builds no light field and writes
/// nothing into an empty cache, yet draws every tree, its meshes finding the sun's path through
/// their crowns in the shadow map. That lighting is checked against the report's geometry
/// frame, whose meshes read it from the light field as the impostors do: grove frame 240 at
/// 320×180 measured 42.2 dB PSNR, with 1.1 % of pixels more than 8 levels off (held to 38 dB
/// and 2.5 %; the nearest of four shadow texels instead of their interpolation gave 37.2 dB).
#[test]
fn meshes_alone_bake_nothing() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let (empty_cache, out, report) = (tmp.join("plan-geometry-cache"), tmp.join("plan-geometry"), tmp.join("plan-geometry-report"));
    for dir in [&empty_cache, &out, &report] {
        let _ = std::fs::remove_dir_all(dir);
    }
    let run = |args: &[&str], cache: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).arg("--cache").arg(cache).current_dir(root()).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
    };
    let plan = run(&["plan", "scenarios/grove.ron", "--trees", "geometry", "--size", "320x180"], &empty_cache);
    assert!(plan.contains("light fields none: the trees are drawn as meshes"), "{plan}");
    assert!(plan.contains("light fields 0.0,"), "the GPU estimate still counts light fields: {plan}");
    let log = run(&["fly", "scenarios/grove.ron", "--trees", "geometry", "--frames", "240..241", "--size", "320x180", "--out", out.to_str().unwrap()], &empty_cache);
    assert!(log.contains("light fields: none baked") && !log.contains("light field "), "{log}");
    let budget: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("budget-240-241.json")).unwrap()).unwrap();
    assert_eq!(budget["resources"]["light_fields"].as_array().unwrap().len(), 0, "{budget}");
    assert_eq!(planned_pipelines(&plan), built_pipelines(&budget), "{plan}");
    assert!(std::fs::read_dir(&empty_cache).map_or(true, |d| d.count() == 0), "the run wrote into the cache");
    let frames = std::fs::read_to_string(out.join("frames-240-241.jsonl")).unwrap();
    let record: serde_json::Value = serde_json::from_str(frames.lines().next().unwrap()).unwrap();
    assert_eq!(record["trees_drawn"], 8, "{record}");

    // The same frame from the report, its meshes lit through the light fields.
    run(&["report", "against-geometry", "scenarios/grove.ron", "--frames", "2", "--size", "320x180", "--out", report.to_str().unwrap()], &cache());
    let ours = image::open(out.join("frame_00240.png")).unwrap().to_rgb8();
    let theirs = image::open(report.join("images/frame_00240_geometry.png")).unwrap().to_rgb8();
    let (mut squares, mut off) = (0.0f64, 0usize);
    for (a, b) in ours.pixels().zip(theirs.pixels()) {
        let d = [0, 1, 2].map(|k| f64::from(a[k]) - f64::from(b[k]));
        squares += d.iter().map(|d| d * d).sum::<f64>();
        off += usize::from(d.iter().any(|d| d.abs() > 8.0));
    }
    let n = f64::from(ours.width() * ours.height());
    let psnr = 10.0 * (255.0f64.powi(2) / (squares / (3.0 * n))).log10();
    let share = off as f64 / n;
    eprintln!("geometry lit from the shadow map against the light field's: {psnr:.2} dB, {:.2} % of pixels off by > 8", 100.0 * share);
    assert!(psnr >= 38.0 && share <= 0.025, "{psnr:.2} dB, {share:.4} of pixels off by > 8 ({} against {})", out.join("frame_00240.png").display(), report.join("images/frame_00240_geometry.png").display());
}
