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
