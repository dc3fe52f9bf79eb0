//! The regression gate as a test engineer drives it, on lavapipe: `sylva bench` twice gives
//! identical counters and no verdict of "slower"; a busy machine during one run never makes
//! an unchanged build "slower"; a denser forest is a regression named by its pass and
//! counters, and its reverse is faster; bad input exits 2.
//!
//! The bench runs are small (320×180, 40 frames of the demo) and one at a time: parallel runs
//! would load the machine for each other.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};

/// One bench run at a time.
static GPU: Mutex<()> = Mutex::new(());

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench").join(name)
}

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).current_dir(root()).output().expect("sylva runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs `sylva bench SCENARIO` into `out` and returns bench.json's path.
fn bench(scenario: &Path, out: &Path) -> PathBuf {
    let _one = GPU.lock().unwrap_or_else(|e| e.into_inner());
    bench_holding_the_gpu(scenario, out)
}

/// `bench`, for a caller that already holds `GPU`.
fn bench_holding_the_gpu(scenario: &Path, out: &Path) -> PathBuf {
    let o = sylva(&["bench", scenario.to_str().unwrap(), "--frames", "40", "--warmup", "8", "--size", "320x180", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("calibration median"), "{}", text(&o));
    out.join("bench.json")
}

/// The unchanged demo's first run: the baseline of these tests.
fn baseline() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| bench(&root().join("scenarios/demo.ron"), &tmp("base")))
}

/// A second run of the unchanged demo.
fn rerun() -> &'static Path {
    static AGAIN: OnceLock<PathBuf> = OnceLock::new();
    AGAIN.get_or_init(|| bench(&root().join("scenarios/demo.ron"), &tmp("again")))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Runs `sylva bench compare NEW BASE` into `out`; returns the exit code and compare.json.
fn compare(new: &Path, base: &Path, out: &Path) -> (i32, serde_json::Value, String) {
    let o = sylva(&["bench", "compare", new.to_str().unwrap(), base.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let code = o.status.code().expect("exits");
    assert!([0, 4, 5].contains(&code), "{}", text(&o));
    for f in ["compare.json", "compare.md", "compare.svg"] {
        assert!(out.join(f).is_file(), "writes {f}");
    }
    (code, json(&out.join("compare.json")), text(&o))
}

fn verdict<'a>(cmp: &'a serde_json::Value, row: &str) -> &'a str {
    cmp["rows"].as_array().unwrap().iter().find(|r| r["name"] == row).unwrap_or_else(|| panic!("no row {row}"))["verdict"].as_str().unwrap()
}

fn no_row_slower(cmp: &serde_json::Value) -> bool {
    cmp["rows"].as_array().unwrap().iter().all(|r| r["verdict"] != "slower")
}

#[test]
fn two_runs_of_one_build_give_identical_counters_and_never_slower_twice_running() {
    let again = rerun();
    let (code, cmp, out) = compare(again, baseline(), &tmp("again"));
    // As `.ci/run` does, a regression by time alone is measured once more: a neighbour on a
    // shared host once slowed the terrain by 29 % against a calibration moved by 4.5 %, which
    // no single comparison tells from a slower shader. Twice running, an unchanged build
    // must not read slower.
    let (code, cmp, out) = if code == 4 && cmp["counters_identical"] == true {
        let confirm = bench(&root().join("scenarios/demo.ron"), &tmp("again-confirm"));
        compare(&confirm, baseline(), &tmp("again-confirm"))
    } else {
        (code, cmp, out)
    };
    assert!(code == 0 || code == 5, "{out}");
    assert_eq!(cmp["counters_identical"], true, "{out}");
    assert!(cmp["counter_changes"].as_array().unwrap().is_empty());
    assert!(no_row_slower(&cmp), "{out}");
    assert_eq!(cmp["paired_frames"], 32);
    let names: Vec<&str> = cmp["rows"].as_array().unwrap().iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["shadow", "shadow_far", "terrain", "terrain_shade", "forest", "forest_light", "sky", "frame"]);
    // What the report holds: the testbed key, counters per pass, normalised times.
    let report = json(again);
    for key in ["adapter", "driver", "cpu", "cores", "lp_num_threads", "size", "trees_mode", "sylva_version"] {
        assert!(report["testbed"].get(key).is_some(), "the testbed key lacks {key}");
    }
    let frame = &report["frames"][0];
    assert_eq!(frame["index"], 8, "the warm-up frames are dropped");
    assert!(frame["counters"]["forest"]["pipeline"]["fragment_invocations"].as_u64().unwrap() > 0, "{frame}");
    assert!(frame["counters"]["terrain"]["work"]["draws"].as_u64().unwrap() > 0, "{frame}");
    let unit = frame["calibration_ms"].as_f64().unwrap();
    let forest_ms = frame["passes_ms"]["forest"].as_f64().unwrap();
    assert!((frame["normalised"]["forest"].as_f64().unwrap() - forest_ms / unit).abs() < 1e-9);
    assert!(report["calibration"]["cv"].as_f64().unwrap() >= 0.0);
}

#[test]
fn several_runs_keep_each_frames_fastest_and_the_work_of_one() {
    let out = tmp("runs");
    let o = {
        let _one = GPU.lock().unwrap_or_else(|e| e.into_inner());
        sylva(&["bench", "scenarios/demo.ron", "--frames", "40", "--warmup", "8", "--size", "320x180", "--runs", "2", "--out", out.to_str().unwrap()])
    };
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("each the fastest of 2 runs"), "{}", text(&o));
    assert!(!text(&o).contains("differ between runs"), "a deterministic flythrough repeats its work: {}", text(&o));
    let (runs, single) = (json(&out.join("bench.json")), json(baseline()));
    assert_eq!(runs["runs"], 2);
    assert_eq!(single["runs"], 1);
    // Both runs' calibrations are kept, the same number each.
    let samples = |r: &serde_json::Value| r["calibration"]["samples"].as_array().unwrap().len();
    assert_eq!(samples(&runs), 2 * samples(&single));
    // Every frame is one run's, whole: the same frames and work as a single run's.
    let frames = |r: &serde_json::Value| r["frames"].as_array().unwrap().clone();
    assert_eq!(frames(&runs).len(), 32);
    for (a, b) in frames(&runs).iter().zip(frames(&single)) {
        assert_eq!((&a["index"], &a["counters"], &a["trees_drawn"]), (&b["index"], &b["counters"], &b["trees_drawn"]));
        let (unit, wall) = (a["calibration_ms"].as_f64().unwrap(), a["wall_ms"].as_f64().unwrap());
        assert!((a["normalised"]["frame"].as_f64().unwrap() - wall / unit).abs() < 1e-9, "{a}");
    }
    // Compared with a single run, the header says so, and the work matches. Its times are
    // not judged here: they rest on separate runs, which the test above holds to the gate.
    let (_, cmp, text) = compare(&out.join("bench.json"), baseline(), &tmp("runs-compare"));
    assert_eq!(cmp["counters_identical"], true, "{text}");
    assert!(text.contains("runs: each frame the fastest of 2 (new) and 1 (base)"), "{text}");
}

#[test]
fn a_busy_machine_during_one_run_never_makes_an_unchanged_build_slower() {
    let judged = |r: &(i32, serde_json::Value, String)| (r.0 == 0 || r.0 == 5) && only_same_or_inconclusive(&r.1);
    let first = loaded_run_against(baseline(), "busy");
    // As `.ci/run` does, a false verdict by time alone is measured once more. The quiet base
    // is no shield from the host: on a shared CI host a neighbour once slowed the base's
    // frames by 18-27 % while its calibration stayed within 5 %, and the loaded run read
    // "faster". So the pair is measured anew, quiet base first; twice running, the load
    // must not give a verdict.
    let (code, cmp, out) = if !judged(&first) && first.1["counters_identical"] == true {
        let quiet = bench(&root().join("scenarios/demo.ron"), &tmp("busy-base-confirm"));
        loaded_run_against(&quiet, "busy-confirm")
    } else {
        first
    };
    assert!(code == 0 || code == 5, "same or inconclusive, never a regression: {out}");
    assert!(no_row_slower(&cmp), "{out}");
    // Nor any other false verdict: under load the gate says "inconclusive" or "same".
    assert!(only_same_or_inconclusive(&cmp), "{out}");
    assert_eq!(cmp["counters_identical"], true, "load changes no counter: {out}");
}

/// Whether every row of a comparison is "same" or "inconclusive": no verdict either way.
fn only_same_or_inconclusive(cmp: &serde_json::Value) -> bool {
    cmp["rows"].as_array().unwrap().iter().all(|r| r["verdict"] == "same" || r["verdict"] == "inconclusive")
}

/// The demo benched while two threads keep the machine's cores busy, compared against `base`
/// into tmp(`name`). The GPU is held from before the load starts until it stops, so that the
/// load disturbs this run alone and no other test's.
fn loaded_run_against(base: &Path, name: &str) -> (i32, serde_json::Value, String) {
    let gpu = GPU.lock().unwrap_or_else(|e| e.into_inner());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let busy: Vec<_> = (0..2)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 1u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                }
                x
            })
        })
        .collect();
    let loaded = bench_holding_the_gpu(&root().join("scenarios/demo.ron"), &tmp(name));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    busy.into_iter().for_each(|t| drop(t.join()));
    drop(gpu);
    compare(&loaded, base, &tmp(name))
}

/// The demo with its forest twice as dense.
fn denser_demo() -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/demo.ron")).unwrap();
    let heightmap = root().join("terrain/jacksboro_fault_dem.png");
    let dense = text
        .replace("\"../terrain/jacksboro_fault_dem.png\"", &format!("{:?}", heightmap.to_str().unwrap()))
        .replace("density_per_ha: 14.0", "density_per_ha: 28.0")
        .replace("density_per_ha: 12.0", "density_per_ha: 24.0");
    assert_ne!(dense, text);
    let path = tmp("demo_dense.ron");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, dense).unwrap();
    path
}

#[test]
fn a_denser_forest_is_a_regression_of_the_forest_named_by_its_counters_and_the_reverse_is_faster() {
    let dense = bench(&denser_demo(), &tmp("dense"));
    let (code, cmp, out) = compare(&dense, baseline(), &tmp("dense"));
    assert_eq!(code, 4, "{out}");
    let changes = cmp["counter_changes"].as_array().unwrap();
    let named = |pass: &str, counter: &str, v: &str| changes.iter().any(|c| c["pass"] == pass && c["counter"] == counter && c["verdict"] == v);
    assert!(named("forest", "instances", "slower") && named("forest", "fragment invocations", "slower"), "{out}");
    assert!(named("frame", "trees in view", "slower") && named("shadow", "instances", "slower"), "{out}");
    assert!(!changes.iter().any(|c| c["pass"] == "sky" || c["pass"] == "terrain"), "the sky and terrain did the same work: {out}");
    let noisy = cmp["calibration"]["too_noisy"] == true;
    assert!(verdict(&cmp, "forest") == "slower" || noisy && verdict(&cmp, "forest") == "inconclusive", "{out}");
    assert!(out.contains("REGRESSION") && out.contains("forest: instances"), "{out}");

    // The reverse: every counter that changed shows less work, and the forest is faster. The
    // passes the density leaves alone are timed across two separate runs, so on a busy host
    // their times may move past the threshold (measured: terrain +15.0 % once); such a time
    // row is the only thing that may fail the comparison, never a counter.
    let (code, back, out) = compare(baseline(), &dense, &tmp("sparse"));
    assert!(back["counter_changes"].as_array().unwrap().iter().all(|c| c["verdict"] == "faster"), "{out}");
    let noisy = back["calibration"]["too_noisy"] == true;
    assert!(verdict(&back, "forest") == "faster" || noisy, "{out}");
    if code == 4 {
        let slower: Vec<&str> = back["rows"].as_array().unwrap().iter().filter(|r| r["verdict"] == "slower").map(|r| r["name"].as_str().unwrap()).collect();
        assert!(!slower.is_empty() && slower.iter().all(|p| *p != "forest" && *p != "frame"), "less work fails only on an untouched pass's time: {out}");
    } else {
        assert!(code == 0 || code == 5, "{out}");
    }
}

/// The baseline run with its forest pass (and so its frame) slowed by `factor`, as
/// bench.json: real frames, with no other run's timing noise between the two.
fn slowed_copy(factor: f64, name: &str) -> PathBuf {
    let mut report = json(baseline());
    for f in report["frames"].as_array_mut().unwrap() {
        let forest = f["normalised"]["forest"].as_f64().unwrap();
        let added = forest * (factor - 1.0);
        f["normalised"]["forest"] = (forest + added).into();
        f["normalised"]["frame"] = (f["normalised"]["frame"].as_f64().unwrap() + added).into();
    }
    let path = tmp(name).join("bench.json");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, serde_json::to_string(&report).unwrap()).unwrap();
    path
}

#[test]
fn an_injected_forest_slowdown_in_a_real_run_is_caught_above_the_threshold_only() {
    let (code, cmp, out) = compare(&slowed_copy(1.25, "slow25"), baseline(), &tmp("slow25"));
    if cmp["calibration"]["too_noisy"] == true {
        assert_eq!(verdict(&cmp, "forest"), "inconclusive", "{out}");
        return;
    }
    assert_eq!(code, 4, "{out}");
    assert_eq!(verdict(&cmp, "forest"), "slower", "{out}");
    assert_eq!(verdict(&cmp, "terrain"), "same", "{out}");
    let (code, cmp, out) = compare(&slowed_copy(1.05, "slow5"), baseline(), &tmp("slow5"));
    assert_eq!(verdict(&cmp, "forest"), "same", "{out}");
    assert_eq!(code, 0, "{out}");
}

#[test]
fn bless_stores_a_baseline_that_compares() {
    let to = tmp("blessed/baseline.json");
    let o = sylva(&["bench", "bless", baseline().to_str().unwrap(), "--to", to.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let (code, cmp, out) = compare(baseline(), &to, &tmp("blessed"));
    assert_eq!(cmp["counters_identical"], true, "{out}");
    assert!(cmp["rows"].as_array().unwrap().iter().all(|r| r["change"] == 0.0), "a run against itself: {out}");
    // The stored copy carries the run's calibration: a run whose own calibration was too
    // noisy to judge times (its robust CV over the limit) stays unjudged against its copy too.
    if cmp["calibration"]["too_noisy"] == true {
        assert!(cmp["calibration"]["new_cv"].as_f64().unwrap() > cmp["calibration"]["max_cv"].as_f64().unwrap(), "{out}");
        assert_eq!(code, 5, "{out}");
        assert!(cmp["rows"].as_array().unwrap().iter().all(|r| r["verdict"] == "inconclusive"), "{out}");
    } else {
        assert_eq!(code, 0, "a run against itself: {out}");
        assert!(cmp["rows"].as_array().unwrap().iter().all(|r| r["verdict"] == "same"), "{out}");
    }
}

#[test]
fn bad_bench_input_exits_2_naming_the_file() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\n  \"format\": 1,\n  \"testbed\": [\n").unwrap();
    let missing = dir.join("missing.json");
    let cases: Vec<(Vec<String>, String)> = vec![
        (vec!["bench".into(), "compare".into(), broken.display().to_string(), broken.display().to_string()], format!("{}:4:", broken.display())),
        (vec!["bench".into(), "compare".into(), missing.display().to_string(), broken.display().to_string()], missing.display().to_string()),
        (vec!["bench".into(), "bless".into(), broken.display().to_string()], broken.display().to_string()),
        (vec!["bench".into(), "compare".into(), "a.json".into(), "b.json".into(), "--threshold".into(), "0%".into()], "--threshold".into()),
        (vec!["bench".into(), "scenarios/demo.ron".into(), "--frames".into(), "10".into(), "--warmup".into(), "10".into()], "--warmup 10".into()),
        (vec!["bench".into()], "SCENARIO".into()),
        (vec!["bench".into(), "tests/bad_scenarios/nan_size.ron".into()], "nan_size.ron:9:30".into()),
    ];
    for (args, says) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = sylva(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(&says), "{args:?} should say {says:?}: {}", text(&o));
        assert!(!text(&o).contains("panicked"), "{}", text(&o));
    }
}
