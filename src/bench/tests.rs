//! The gate's rules on synthetic runs with known answers: noise alone is "same", a known
//! slowdown is "slower" on its own pass, a counter change is named, a noisy calibration is
//! "inconclusive", another machine is advisory.

use super::compare::{compare, CompareOptions, Outcome, Verdict, INCONCLUSIVE_EXIT, REGRESSION_EXIT};
use super::*;
use crate::budget::{PassWork, PipelineCounts};

/// Deterministic noise in [−0.5, 0.5) for (run, frame, row).
fn noise(run: u64, frame: u64, row: u64) -> f64 {
    let mut h = run.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ frame.wrapping_mul(0xBF58_476D_1CE4_E5B9) ^ row.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 31;
    h = h.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    h ^= h >> 29;
    (h % 10_000) as f64 / 10_000.0 - 0.5
}

fn testbed() -> Testbed {
    Testbed {
        adapter: "llvmpipe (LLVM 15.0.6, 256 bits)".into(),
        backend: "vulkan".into(),
        driver: "llvmpipe Mesa 22.3.6 (LLVM 15.0.6)".into(),
        cpu: "AMD EPYC".into(),
        cores: 2,
        lp_num_threads: None,
        size: [640, 360],
        trees_mode: "hybrid".into(),
        sylva_version: "0.1.0".into(),
    }
}

/// A run of 120 frames: passes of 3 and 8 cu, noisy by ±`jitter`, the forest slowed by
/// `forest_factor`, its instances scaled by `instance_factor`, and a calibration of CV `cv`.
fn run(seed: u64, jitter: f64, forest_factor: f64, instance_factor: f64, cv: f64) -> BenchReport {
    let frames = (10..130)
        .map(|k| {
            let terrain = 3.0 * (1.0 + jitter * noise(seed, k, 1));
            let forest = 8.0 * forest_factor * (1.0 + jitter * noise(seed, k, 2)) * (1.0 + 0.2 * (k as f64 / 20.0).sin());
            let unit = 14.0;
            let counters = BTreeMap::from([
                ("terrain".to_owned(), PassCounters { work: PassWork { draws: 5, instances: 80 }, pipeline: Some(PipelineCounts { fragment_invocations: 1_000_000, ..Default::default() }) }),
                ("forest".to_owned(), PassCounters { work: PassWork { draws: 3, instances: (1800.0 * instance_factor) as u64 }, pipeline: None }),
            ]);
            BenchFrame {
                index: k,
                sim_time_s: k as f64 / 60.0,
                calibration_ms: unit,
                wall_ms: unit * (terrain + forest),
                cpu_ms: 0.5,
                passes_ms: BTreeMap::from([("terrain".to_owned(), unit * terrain), ("forest".to_owned(), unit * forest)]),
                normalised: BTreeMap::from([("terrain".to_owned(), terrain), ("forest".to_owned(), forest), ("frame".to_owned(), terrain + forest)]),
                counters,
                trees_drawn: 1800,
                trees_by_mode: BTreeMap::from([("hybrid".to_owned(), 1800)]),
                terrain_triangles: 20_000,
            }
        })
        .collect();
    BenchReport {
        format: FORMAT,
        testbed: testbed(),
        scenario: "demo".into(),
        frames_rendered: 130,
        warmup: 10,
        runs: 1,
        pipeline_statistics: true,
        texture_bytes: 70 << 20,
        calibration: CalibrationSummary { every_frames: 4, repeats: 3, median_ms: 14.0, cv: 2.0 * cv, robust_cv: cv, samples: Vec::new() },
        frames,
    }
}

fn row<'a>(c: &'a compare::Comparison, name: &str) -> &'a compare::TimeRow {
    c.rows.iter().find(|r| r.name == name).unwrap_or_else(|| panic!("no row {name}"))
}

#[test]
fn two_noisy_runs_of_one_build_compare_as_the_same() {
    let opts = CompareOptions::default();
    for seed in 1..=10 {
        let c = compare(&run(seed, 0.2, 1.0, 1.0, 0.01), &run(100 + seed, 0.2, 1.0, 1.0, 0.01), &opts).unwrap();
        assert_eq!(c.outcome, Outcome::Pass, "seed {seed}:\n{}", c.text());
        assert!(c.rows.iter().all(|r| r.verdict == Verdict::Same), "{}", c.text());
        assert!(c.counters_identical && c.counter_changes.is_empty());
        assert_eq!(c.paired_frames, 120);
        assert_eq!(c.rows.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(), ["terrain", "forest", "frame"]);
    }
}

#[test]
fn a_slower_forest_is_a_regression_of_the_forest_and_its_reverse_is_faster() {
    let opts = CompareOptions::default();
    let (base, slow) = (run(1, 0.2, 1.0, 1.0, 0.01), run(2, 0.2, 1.3, 1.0, 0.01));
    let c = compare(&slow, &base, &opts).unwrap();
    assert_eq!(c.outcome, Outcome::Regression);
    assert_eq!(c.outcome.exit_code(), REGRESSION_EXIT);
    let forest = row(&c, "forest");
    assert_eq!(forest.verdict, Verdict::Slower, "{}", c.text());
    assert!((forest.change - 0.3).abs() < 0.05 && forest.interval[0] > 0.0, "{forest:?}");
    assert_eq!(row(&c, "terrain").verdict, Verdict::Same);
    assert!(c.regressions.iter().any(|r| r.starts_with("forest: time")), "{:?}", c.regressions);
    let back = compare(&base, &slow, &opts).unwrap();
    assert_eq!(row(&back, "forest").verdict, Verdict::Faster, "{}", back.text());
    assert_eq!(back.outcome, Outcome::Pass);
    // Under the threshold: the same.
    let c = compare(&run(2, 0.2, 1.1, 1.0, 0.01), &base, &opts).unwrap();
    assert_eq!(row(&c, "forest").verdict, Verdict::Same, "{}", c.text());
    assert_eq!(c.outcome, Outcome::Pass);
}

#[test]
fn a_counter_change_is_named_with_its_pass_and_decides_on_its_own() {
    let opts = CompareOptions::default();
    let base = run(1, 0.2, 1.0, 1.0, 0.01);
    // 5 % more forest instances and no change in time: a regression by the counters alone.
    let more = run(2, 0.2, 1.0, 1.05, 0.01);
    let c = compare(&more, &base, &opts).unwrap();
    assert_eq!(c.outcome, Outcome::Regression, "{}", c.text());
    assert_eq!(c.counter_changes.len(), 1, "{:?}", c.counter_changes);
    let change = &c.counter_changes[0];
    assert_eq!((change.pass.as_str(), change.counter.as_str(), change.verdict), ("forest", "instances", Verdict::Slower));
    assert!(c.regressions.iter().any(|r| r.starts_with("forest: instances")), "{:?}", c.regressions);
    assert!(!c.counters_identical);
    // Less work is reported, and is no regression.
    let back = compare(&base, &more, &opts).unwrap();
    assert_eq!(back.counter_changes[0].verdict, Verdict::Faster);
    assert_eq!(back.outcome, Outcome::Pass);
    // Within 1 %: not reported.
    let c = compare(&run(2, 0.2, 1.0, 1.005, 0.01), &base, &opts).unwrap();
    assert!(c.counter_changes.is_empty() && !c.counters_identical && c.outcome == Outcome::Pass);
}

#[test]
fn a_noisy_calibration_gives_inconclusive_never_slower() {
    let opts = CompareOptions::default();
    let base = run(1, 0.2, 1.0, 1.0, 0.01);
    for factor in [1.0, 1.3] {
        let c = compare(&run(2, 0.2, factor, 1.0, 0.25), &base, &opts).unwrap();
        assert!(c.calibration.too_noisy);
        assert!(c.rows.iter().all(|r| r.verdict == Verdict::Inconclusive), "{}", c.text());
        assert_eq!(c.outcome, Outcome::Inconclusive);
        assert_eq!(c.outcome.exit_code(), INCONCLUSIVE_EXIT);
    }
    // A calibration that moved by more than 10 % between the runs (a sustained load).
    let mut loaded = run(2, 0.2, 1.0, 1.0, 0.01);
    loaded.calibration.median_ms = 14.0 * 1.9;
    let c = compare(&loaded, &base, &opts).unwrap();
    assert!(c.calibration.too_noisy && c.outcome == Outcome::Inconclusive, "{}", c.text());
    assert!(c.text().contains("the machine changed between the runs"), "{}", c.text());
    loaded.calibration.median_ms = 14.0 * 1.12;
    assert_eq!(compare(&loaded, &base, &opts).unwrap().outcome, Outcome::Inconclusive, "a host busier by 12 %");
    loaded.calibration.median_ms = 14.0 * 1.05;
    assert_eq!(compare(&loaded, &base, &opts).unwrap().outcome, Outcome::Pass);
    // Times beyond the threshold that the interval cannot separate from zero: very noisy
    // frames (±150 %) around a 20 % slowdown.
    let c = compare(&run(2, 3.0, 1.2, 1.0, 0.01), &run(1, 3.0, 1.0, 1.0, 0.01), &opts).unwrap();
    let forest = row(&c, "forest");
    assert_ne!(forest.verdict, Verdict::Slower, "{}", c.text());
}

#[test]
fn another_machine_makes_times_advisory_and_another_workload_is_judged() {
    let opts = CompareOptions::default();
    let base = run(1, 0.2, 1.0, 1.0, 0.01);
    let mut other_cpu = run(2, 0.2, 1.5, 1.0, 0.01);
    other_cpu.testbed.cpu = "Intel Xeon".into();
    let c = compare(&other_cpu, &base, &opts).unwrap();
    assert!(c.times_advisory && !c.counters_advisory);
    assert_eq!(row(&c, "forest").verdict, Verdict::Slower, "still computed and shown");
    assert_eq!(c.outcome, Outcome::Pass, "advisory times do not decide");
    assert!(c.text().contains("advisory"), "{}", c.text());
    // The counters still decide on the same adapter.
    let mut more = run(2, 0.2, 1.0, 1.1, 0.01);
    more.testbed.lp_num_threads = Some("1".into());
    assert_eq!(compare(&more, &base, &opts).unwrap().outcome, Outcome::Regression);
    // Another driver: the counters are advisory too.
    more.testbed.driver = "llvmpipe Mesa 24.2.8 (LLVM 19.1.4)".into();
    let c = compare(&more, &base, &opts).unwrap();
    assert!(c.counters_advisory && c.outcome == Outcome::Pass, "{}", c.text());
    // Another tree mode on the same machine is a change of workload, judged as such.
    let mut hybrid = run(2, 0.2, 1.3, 1.0, 0.01);
    hybrid.testbed.trees_mode = "iterative".into();
    let c = compare(&hybrid, &base, &opts).unwrap();
    assert!(!c.times_advisory && c.testbed_differences == ["trees: hybrid vs iterative"], "{:?}", c.testbed_differences);
    assert_eq!(c.outcome, Outcome::Regression);
}

#[test]
fn runs_without_a_frame_in_common_are_refused() {
    let base = run(1, 0.2, 1.0, 1.0, 0.01);
    let mut later = run(2, 0.2, 1.0, 1.0, 0.01);
    later.frames.iter_mut().for_each(|f| f.index += 1000);
    let err = compare(&later, &base, &CompareOptions::default()).unwrap_err();
    assert!(err.contains("share no frame"), "{err}");
    later.frames.clear();
    assert!(compare(&later, &base, &CompareOptions::default()).is_err());
}

#[test]
fn reports_survive_a_round_trip_and_bad_files_are_refused_with_their_position() {
    let dir = std::env::temp_dir().join(format!("sylva-bench-{}", std::process::id()));
    let report = run(1, 0.2, 1.0, 1.0, 0.01);
    let path = dir.join("bench.json");
    report.save(&path).unwrap();
    let back = BenchReport::load(&path).unwrap();
    // Counters and keys exactly; times to the last bits (JSON's decimal form).
    assert_eq!((&back.testbed, back.texture_bytes, back.frames.len()), (&report.testbed, report.texture_bytes, report.frames.len()));
    for (a, b) in back.frames.iter().zip(&report.frames) {
        assert_eq!((&a.counters, &a.trees_by_mode, a.index), (&b.counters, &b.trees_by_mode, b.index));
        assert!(a.normalised.iter().zip(&b.normalised).all(|((ka, va), (kb, vb))| ka == kb && (va - vb).abs() <= 1e-12 * vb.abs()));
    }
    std::fs::write(&path, "{\n  \"format\": 1,\n  \"testbed\": 7\n}").unwrap();
    match BenchReport::load(&path) {
        Err(BenchFileError::Parse { line, column, .. }) => assert_eq!((line, column), (3, 14)),
        other => panic!("{other:?}"),
    }
    let mut old = report.clone();
    old.format = 0;
    old.save(&path).unwrap();
    assert!(matches!(BenchReport::load(&path), Err(BenchFileError::Invalid { .. })));
    assert!(matches!(BenchReport::load(&dir.join("missing.json")), Err(BenchFileError::Io { .. })));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_plot_marks_each_regressed_row_and_the_table_names_it() {
    let base = run(1, 0.2, 1.0, 1.0, 0.01);
    let slow = run(2, 0.2, 1.3, 1.0, 0.01);
    let c = compare(&slow, &base, &CompareOptions::default()).unwrap();
    let svg = plot::svg(&c, &slow, &base);
    // The forest (+30 %) and so the frame (+22 %) regressed; the terrain did not.
    let slower: Vec<&str> = c.rows.iter().filter(|r| r.verdict == Verdict::Slower).map(|r| r.name.as_str()).collect();
    assert_eq!(slower, ["forest", "frame"], "{}", c.text());
    assert_eq!(svg.matches("<path").count(), 2, "a marker on each");
    assert!(svg.contains("slower +") && svg.trim_end().ends_with("</svg>"));
    let md = c.markdown();
    assert!(md.starts_with("### sylva bench: REGRESSION") && md.contains("| forest |"), "{md}");
    assert_eq!(default_baseline_path(&base.testbed), std::path::Path::new("bench/baseline-lavapipe.json"));
    let mut gpu = base.testbed.clone();
    gpu.adapter = "NVIDIA GeForce RTX 4090".into();
    assert_eq!(default_baseline_path(&gpu), std::path::Path::new("bench/baseline-nvidia-geforce-rtx-4090.json"));
}

/// `run` with a shadow pass of `cost` cu drawn only in every eighth frame (a cached map's
/// refresh).
fn with_refreshes(mut r: BenchReport, seed: u64, cost: f64) -> BenchReport {
    for f in r.frames.iter_mut().filter(|f| f.index % 8 == 0) {
        let shadow = cost * (1.0 + 0.2 * noise(seed, f.index, 3));
        f.normalised.insert("shadow".to_owned(), shadow);
        f.passes_ms.insert("shadow".to_owned(), f.calibration_ms * shadow);
    }
    r
}

#[test]
fn a_pass_only_some_frames_run_is_judged_by_its_mean_per_frame() {
    let opts = CompareOptions::default();
    let base = with_refreshes(run(1, 0.2, 1.0, 1.0, 0.01), 1, 12.0);
    let same = compare(&with_refreshes(run(2, 0.2, 1.0, 1.0, 0.01), 2, 12.0), &base, &opts).unwrap();
    let shadow = row(&same, "shadow");
    assert!(shadow.amortised && shadow.frames == 120, "{shadow:?}");
    // 15 of 120 frames pay 12 cu: 1.5 cu a frame, against a frame of about 11 cu.
    assert!((shadow.base_cu - 1.5).abs() < 0.15, "{shadow:?}");
    assert_eq!(shadow.verdict, Verdict::Same, "{}", same.text());
    assert!(same.text().contains("shadow (mean)"), "{}", same.text());
    let slower = compare(&with_refreshes(run(2, 0.2, 1.0, 1.0, 0.01), 2, 18.0), &base, &opts).unwrap();
    let shadow = row(&slower, "shadow");
    assert_eq!(shadow.verdict, Verdict::Slower, "{}", slower.text());
    // +50 % in cost, give or take the ±10 % noise of 15 refreshes a run.
    assert!((shadow.change - 0.5).abs() < 0.15, "{shadow:?}");
    // A small pass whose mean moves the frame's by under 2.5 % is the same however large its
    // own change: a few costly frames carry such a mean.
    let small = with_refreshes(run(1, 0.2, 1.0, 1.0, 0.01), 1, 0.2);
    let stalled = compare(&with_refreshes(run(2, 0.2, 1.0, 1.0, 0.01), 2, 0.4), &small, &opts).unwrap();
    let shadow = row(&stalled, "shadow");
    assert!(shadow.change > 0.5, "{shadow:?}");
    assert_eq!(shadow.verdict, Verdict::Same, "{}", stalled.text());
    assert!(shadow.why.contains("under 2.5 %"), "{shadow:?}");
    // A pass the new run no longer draws at all is faster, not missing.
    let gone = compare(&run(2, 0.2, 1.0, 1.0, 0.01), &base, &opts).unwrap();
    assert!(gone.rows.iter().all(|r| r.name != "shadow") || row(&gone, "shadow").verdict != Verdict::Slower, "{}", gone.text());
}
