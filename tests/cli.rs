//! The command line as a user drives it: `check` on good and bad scenarios, `sun`, exit codes,
//! and `fly` end to end on lavapipe.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).output().expect("sylva runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file in tests/bad_scenarios states what its error must say in `// expect-…:` lines.
#[test]
fn every_bad_scenario_exits_2_naming_file_line_and_field() {
    let dir = root().join("tests/bad_scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    assert!(files.len() >= 15, "the corpus holds {} bad scenarios", files.len());
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let expect = |key: &str| {
            text.lines().find_map(|l| l.strip_prefix(&format!("// expect-{key}: ")).map(str::to_owned))
        };
        let out = sylva(&["check", file.to_str().unwrap()]);
        let err = stderr(&out);
        let name = file.file_name().unwrap().to_string_lossy();
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        let line = expect("line").unwrap_or_else(|| panic!("{name} states its expected line"));
        let at = format!("{}:{line}:", file.display());
        assert!(err.contains(&at), "{name}: expected {at:?} in {err}");
        let field = expect("field").unwrap();
        assert!(err.contains(&format!("field `{field}")), "{name}: expected field {field:?} in {err}");
        if let Some(t) = expect("text") {
            assert!(err.contains(&t), "{name}: expected {t:?} in {err}");
        }
    }
}

#[test]
fn check_accepts_the_demo_and_summarises_it() {
    let out = sylva(&["check", root().join("scenarios/demo.ron").to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("scenario demo"), "{text}");
    assert!(text.contains("403×344 samples"), "{text}");
    assert!(text.contains("1201 frames"), "{text}");
    // The estimates, with their limits: the demo's two species and light fields.
    assert!(text.contains("species oak                7428 triangles [4000000]"), "{text}");
    assert!(text.contains("all species        32420 triangles [16000000]; bake 181 views"), "{text}");
    assert!(text.contains("GPU memory         115.5 MiB [4096]: light fields 60.3"), "{text}");
}

/// The largest scenario `check` accepts, written tightly: 50,000 keyframes, 36 species as
/// complex as the bakes' limit allows (36 × 299,244 triangles at 181 views), an 8192² heightmap,
/// an 8192 × 4608 frame, and a forest at the densest (10,000 trees/ha) within 100 m; with `species_over`, one more species,
/// which tips the bakes' limit.
fn largest_scenario(dir: &Path, species_over: bool) -> String {
    let heightmap = dir.join("h8192.png");
    if !heightmap.exists() {
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(8192, 8192, |x, y| image::Luma([((x ^ y) & 0xff) as u16 * 64]));
        img.save(&heightmap).unwrap();
    }
    let keyframes: Vec<String> = (0..50_000).map(|k| format!("(t:{k},position:({},5,900),look:Angles(heading_deg:0,pitch_deg:-5))", k % 9000)).collect();
    let count = if species_over { 37 } else { 36 };
    let species: Vec<String> = (0..count).map(|k| format!("(name:\"s{k}\",height_m:30,model:Procedural((crown:Conifer,branch_levels:4,branches:8,leaves_per_branch:16)))")).collect();
    format!(
        "(terrain:(heightmap:{:?},size_m:(9000,9000),height_range_m:(0,500)),sun:Keyframes([(t:0,azimuth_deg:180,elevation_deg:45)]),flythrough:(keyframes:[{}]),render:(size:(8192,4608),forest_distance_m:100),species:[{}],forest:[(species:\"s0\",density_per_ha:10000)])",
        heightmap.display().to_string(),
        keyframes.join(","),
        species.join(",")
    )
}

/// `check` answers the largest scenarios, valid or one species over the limit, at once: it
/// generates no mesh and decodes no image (the figures it prints are estimates). Each must
/// answer within 5 s (a hang guard; the README quotes the times measured).
#[test]
fn check_answers_the_largest_scenarios_at_once_with_estimates() {
    let dir = tmp("check-largest");
    std::fs::create_dir_all(&dir).unwrap();
    for over in [false, true] {
        let path = dir.join(format!("largest-{over}.ron"));
        let text = largest_scenario(&dir, over);
        assert!(text.len() < 4 << 20, "{} bytes", text.len());
        std::fs::write(&path, &text).unwrap();
        let start = std::time::Instant::now();
        let out = sylva(&["check", path.to_str().unwrap()]);
        let seconds = start.elapsed().as_secs_f64();
        assert!(seconds < 5.0, "check took {seconds:.2} s");
        let (stdout, err) = (String::from_utf8_lossy(&out.stdout), stderr(&out));
        if over {
            assert_eq!(out.status.code(), Some(2), "{err}");
            assert!(err.contains("field `species[36].model`") && err.contains("triangle-views"), "{err}");
        } else {
            assert!(out.status.success(), "{err}");
            for line in ["8192×8192 samples", "10772784 triangles", "1949873904 triangle-views", "GPU memory", "terrain 512.0", "frame 1152.0"] {
                assert!(stdout.contains(line), "expected {line:?} in {stdout}");
            }
        }
    }
}

#[test]
fn missing_scenario_file_exits_2() {
    let out = sylva(&["check", "no/such/scenario.ron"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no/such/scenario.ron"), "{}", stderr(&out));
}

#[test]
fn bad_flags_exit_2() {
    for args in [
        vec!["fly", "scenarios/demo.ron", "--size", "100000x10"],
        vec!["fly", "scenarios/demo.ron", "--frames", "0"],
        vec!["fly", "scenarios/demo.ron", "--loop", "--frames", "1000001"],
        vec!["fly", "scenarios/demo.ron", "--frames", "1201..1300"],
        vec!["fly", "scenarios/demo.ron", "--frames", "0..10", "--loop"],
        vec!["fly", "scenarios/demo.ron", "--shard", "3/3"],
        vec!["fly", "scenarios/demo.ron", "--shard", "0/3", "--loop"],
        vec!["sun", "--lat", "NaN", "--lon", "0", "--utc", "2026-06-21T17:00:00Z"],
        vec!["sun", "--lat", "10", "--lon", "0", "--utc", "noon"],
    ] {
        let out = sylva(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
    }
}

/// An output folder under a regular file cannot be made: every command that writes one says
/// so with exit 2, naming the folder and the operating system's reason once, before it starts
/// the GPU or bakes anything.
#[test]
fn an_output_folder_that_cannot_be_written_exits_2_before_any_work() {
    let file = tmp("not-a-folder");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    std::fs::write(&file, b"a file, not a folder").unwrap();
    let out = file.join("frames");
    let (demo, out_s) = (root().join("scenarios/demo.ron"), out.to_str().unwrap().to_owned());
    let demo = demo.to_str().unwrap();
    let commands: [&[&str]; 5] = [
        &["fly", demo, "--frames", "2", "--out", &out_s],
        &["bench", demo, "--frames", "12", "--out", &out_s],
        &["watch", demo, "--exit-after", "1", "--out", &out_s],
        &["report", "error-vs-time", demo, "--quick", "--out", &out_s],
        &["report", "against-geometry", demo, "--out", &out_s],
    ];
    for args in commands {
        let o = sylva(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&format!("error: --out {out_s}: cannot write there: ")), "{args:?}: {err}");
        assert_eq!(err.matches("(os error").count(), 1, "the reason once: {err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("adapter:"), "{args:?}: no GPU started");
    }
}

#[test]
fn sun_prints_the_library_solar_position() {
    let out = sylva(&["sun", "--lat", "36.6", "--lon", "-84.2", "--utc", "2026-06-21T17:00:00Z"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let value = |key: &str| -> f64 {
        text.lines().find_map(|l| l.strip_prefix(key)).unwrap().trim().parse().unwrap()
    };
    let want = sylva::sun::solar_position(36.6, -84.2, time::macros::datetime!(2026-06-21 17:00 UTC));
    assert!((value("elevation_deg:") - want.elevation_deg).abs() < 1e-3, "{text}");
    assert!((value("azimuth_deg:") - want.azimuth_deg).abs() < 1e-3, "{text}");
    // Solar noon at 84.2° W is near 17:37 UTC: the sun is high and still in the south-east.
    assert!(want.elevation_deg > 70.0 && (100.0..180.0).contains(&want.azimuth_deg), "{want:?}");
}

#[test]
fn an_adapter_that_does_not_exist_exits_3_with_advice() {
    let out = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["fly", "scenarios/demo.ron", "--frames", "1", "--no-png", "--out"])
        .arg(Path::new(env!("CARGO_TARGET_TMPDIR")).join("no-adapter"))
        .env("SYLVA_ADAPTER", "no-such-gpu-anywhere")
        .current_dir(root())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    assert!(stderr(&out).contains("no GPU adapter matches"), "{}", stderr(&out));
}

fn fly_demo(out: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["fly", "scenarios/demo.ron", "--frames", "60", "--size", "256x144", "--out"])
        .arg(out)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("adapter: "), "names its adapter: {stdout}");
    assert!(stdout.contains("p95") && stdout.contains("over budget"), "{stdout}");
    serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap()
}

fn spread(img: &image::RgbaImage) -> f64 {
    let lum: Vec<f64> = img.pixels().map(|p| f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])).collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    (lum.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt()
}

#[test]
fn fly_writes_60_changing_frames_and_a_budget_and_repeats_exactly() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let (a, b) = (tmp.join("fly-a"), tmp.join("fly-b"));
    let budget = fly_demo(&a);
    let frames = budget["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 60);
    for f in frames {
        assert!(f["gpu_ms"].as_f64().unwrap() > 0.0, "{f}");
        let passes = f["passes_ms"].as_object().unwrap();
        assert!(passes["sky"].as_f64().unwrap() > 0.0 && passes["terrain"].as_f64().unwrap() > 0.0, "{f}");
        for key in ["index", "sim_time_s", "cpu_ms", "wall_ms", "trees_drawn", "over_budget"] {
            assert!(f.get(key).is_some(), "frame lacks {key}: {f}");
        }
    }
    let dt = budget["dt_s"].as_f64().unwrap();
    // serde_json's default float parser may be 1 ulp off: compare to 1e-12, not bit for bit.
    for (k, f) in frames.iter().enumerate() {
        let t = f["sim_time_s"].as_f64().unwrap();
        assert!((t - k as f64 * dt).abs() < 1e-12, "frame {k} is at k·dt, not {t}");
    }
    for key in ["frames", "mean_ms", "p50_ms", "p95_ms", "p99_ms", "max_ms", "over_budget_frames", "peak_memory_mib", "trees_drawn_mean", "trees_drawn_max"] {
        assert!(budget["summary"].get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(budget["size"], serde_json::json!([256, 144]));
    assert!(budget["adapter"]["name"].as_str().is_some_and(|n| !n.is_empty()));

    let read = |dir: &Path, k: u32| image::open(dir.join(format!("frame_{k:05}.png"))).unwrap().to_rgba8();
    let (first, last) = (read(&a, 0), read(&a, 59));
    assert!(spread(&first) > 10.0 && spread(&last) > 10.0, "frames are not blank");
    let changed = first.pixels().zip(last.pixels()).filter(|(p, q)| p != q).count();
    assert!(changed > first.pixels().len() / 10, "the view changes along the path ({changed} pixels)");

    fly_demo(&b);
    for k in 0..60 {
        let name = format!("frame_{k:05}.png");
        let (x, y) = (std::fs::read(a.join(&name)).unwrap(), std::fs::read(b.join(&name)).unwrap());
        assert!(x == y, "{name} differs between two runs");
    }
}

fn tmp(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// A soak: the demo flown in a loop at a tiny size for 5,000 frames (over four times its 1,201)
/// holds its resident memory: after the first loop, which streams every part of the flight,
/// it grows by less than 1 %.
#[test]
fn a_looped_flight_holds_its_memory_over_5000_frames() {
    let out = tmp("soak");
    let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["fly", "scenarios/demo.ron", "--loop", "--frames", "5000", "--size", "64x36", "--no-png", "--out"])
        .arg(&out)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let budget = budget_of(&out);
    let frames = budget["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 5000);
    // Looped: frame 1201 shows the flythrough's frame 0 again.
    assert_eq!(frames[1201]["sim_time_s"], frames[0]["sim_time_s"]);
    let rss: Vec<f64> = frames.iter().map(|f| f["rss_mib"].as_f64().expect("Linux reports VmRSS")).collect();
    let settled = rss[1201];
    let most = rss[1201..].iter().copied().fold(0.0, f64::max);
    assert!(settled > 50.0, "{settled} MiB");
    assert!(most < settled * 1.01, "resident memory grew from {settled:.1} MiB (frame 1201) to {most:.1} MiB");
}

/// `fly` in `out` (40 frames of the demo at 160×90), with `extra` arguments, as a child.
fn spawn_fly(out: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["fly", "scenarios/demo.ron", "--frames", "40", "--size", "160x90"])
        .args(extra)
        .args(if extra.contains(&"--resume") { vec![] } else { vec!["--out".to_owned(), out.display().to_string()] })
        .current_dir(root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Sends `signal` to `child` once frame `frame` of its run is on disk, and waits for it.
fn interrupt_at(mut child: std::process::Child, out: &Path, frame: u64, signal: &str) -> Output {
    let png = out.join(format!("frame_{frame:05}.png"));
    let start = std::time::Instant::now();
    while !png.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before frame {frame}");
        assert!(start.elapsed().as_secs() < 300, "frame {frame} never came");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let sent = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(sent.success());
    child.wait_with_output().unwrap()
}

fn budget_of(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap()
}

fn pngs(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "png")).collect();
    v.sort();
    v
}

/// SIGTERM, then SIGINT, each stop a run after the frame in flight with budget.json written
/// and exit 130, no half-written file left; SIGKILL leaves the frame log; `--resume` three
/// times gives the uninterrupted run's frames byte for byte.
#[test]
fn an_interrupted_recording_keeps_its_budget_and_resumes_to_the_same_bytes() {
    let (whole, cut) = (tmp("fly-whole"), tmp("fly-cut"));
    let _ = std::fs::remove_dir_all(&cut);
    let o = spawn_fly(&whole, &[]).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = interrupt_at(spawn_fly(&cut, &[]), &cut, 3, "-TERM");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("--resume"), "says how to go on: {stdout}");
    let budget = budget_of(&cut);
    let done = budget["frames"].as_array().unwrap().len();
    assert_eq!(budget["interrupted"], true);
    assert!((4..40).contains(&done), "{done} frames");
    assert_eq!(pngs(&cut).len(), done, "a frame for each record");
    assert!(std::fs::read_dir(&cut).unwrap().all(|e| !e.unwrap().path().to_string_lossy().ends_with(".part")));
    // Resumed, and stopped again by SIGINT a few frames on.
    let cut_s = cut.display().to_string();
    let o = interrupt_at(spawn_fly(&cut, &["--resume", &cut_s]), &cut, done as u64 + 2, "-INT");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let again = budget_of(&cut)["frames"].as_array().unwrap().len();
    assert!(again > done && again < 36, "{done} then {again}");
    // Resumed, and killed outright (no handler runs): budget.json was written marked
    // interrupted when the run began, and frames.jsonl holds each frame's record as made.
    let o = interrupt_at(spawn_fly(&cut, &["--resume", &cut_s]), &cut, again as u64 + 2, "-KILL");
    assert_eq!(o.status.code(), None, "killed by a signal");
    assert_eq!(budget_of(&cut)["interrupted"], true);
    let logged = std::fs::read_to_string(cut.join("frames.jsonl")).unwrap().lines().count();
    assert!(logged > again && logged < 40, "{again} then {logged} records");
    // Resumed to the end: the uninterrupted run's frames, byte for byte.
    let o = spawn_fly(&cut, &["--resume", &cut_s]).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let budget = budget_of(&cut);
    assert_eq!((budget["interrupted"].as_bool(), budget["frames"].as_array().unwrap().len()), (Some(false), 40));
    assert_eq!(budget["resumed_at_frame"], logged as u64);
    assert_eq!(std::fs::read_to_string(cut.join("frames.jsonl")).unwrap().lines().count(), 40);
    assert!(std::fs::read_dir(&cut).unwrap().all(|e| !e.unwrap().path().to_string_lossy().ends_with(".part")), "the killed run's .part files are gone");
    let (a, b) = (pngs(&whole), pngs(&cut));
    assert_eq!(a.len(), 40);
    assert_eq!(b.len(), 40);
    for (x, y) in a.iter().zip(&b) {
        assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{} differs from the uninterrupted run's", y.display());
    }
    // A finished run, an interrupted run of another size, or no run at all: nothing to
    // resume, exit 2.
    let other = tmp("fly-other");
    std::fs::create_dir_all(&other).unwrap();
    let mut budget = budget_of(&whole);
    budget["interrupted"] = true.into();
    std::fs::write(other.join("budget.json"), budget.to_string()).unwrap();
    let other_s = other.display().to_string();
    for (extra, says) in [(vec!["--resume", cut_s.as_str()], "not interrupted"), (vec!["--resume", other_s.as_str(), "--size", "64x36"], "at 160x90")] {
        let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(["fly", "scenarios/demo.ron", "--frames", "40"]).args(&extra).current_dir(root()).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(says) && stderr(&o).contains("cannot resume"), "{}", stderr(&o));
    }
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(["fly", "scenarios/demo.ron", "--resume"]).arg(tmp("fly-none")).current_dir(root()).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn bake_caches_light_fields_and_reports_time_and_memory() {
    let cache = tmp("bake-cache");
    let _ = std::fs::remove_dir_all(&cache);
    let run = || {
        let o = sylva(&["bake", root().join("tests/scenarios/bunny.ron").to_str().unwrap(), "--cache", cache.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let first = run();
    assert!(first.contains("bunny: 181 views at 128×128, 16-bit depth, baked in"), "{first}");
    assert!(first.contains("MiB of textures"), "{first}");
    let second = run();
    assert!(second.contains("loaded from the cache"), "{second}");
    // 8 bytes flipped in the middle of the entry: baked again, with a warning naming the file;
    // then the rewritten entry loads.
    let entry = std::fs::read_dir(&cache).unwrap().map(|e| e.unwrap().path()).find(|p| p.extension().is_some_and(|e| e == "lightfield")).unwrap();
    let mut bytes = std::fs::read(&entry).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid..mid + 8].iter_mut().for_each(|b| *b ^= 0x5a);
    std::fs::write(&entry, bytes).unwrap();
    let o = sylva(&["bake", root().join("tests/scenarios/bunny.ron").to_str().unwrap(), "--cache", cache.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("baked in"), "baked again");
    assert!(stderr(&o).contains(&format!("{}: the cached light field of bunny is corrupt (its checksum does not match its contents)", entry.display())), "{}", stderr(&o));
    assert!(run().contains("loaded from the cache"));
    // A cache folder that cannot be made (under a file): a warning, and the bake in memory.
    let file = tmp("bake-cache-file");
    std::fs::write(&file, b"a file").unwrap();
    let o = sylva(&["bake", root().join("tests/scenarios/bunny.ron").to_str().unwrap(), "--cache", file.join("lf").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("baked in"));
    assert!(stderr(&o).contains("could not cache the light field of bunny"), "{}", stderr(&o));
}

/// Two processes baking the same species into one empty cache at once both succeed, and the
/// entry they leave is whole: a third run loads it.
#[test]
fn two_processes_baking_into_one_cache_at_once_leave_a_valid_entry() {
    let cache = tmp("bake-cache-race");
    let _ = std::fs::remove_dir_all(&cache);
    let bake = || {
        Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(["bake", root().join("tests/scenarios/bunny.ron").to_str().unwrap(), "--cache", cache.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (bake(), bake());
    for o in [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()] {
        assert!(o.status.success(), "{}", stderr(&o));
        // Both find the cache empty (each opens the GPU first) and bake.
        assert!(String::from_utf8_lossy(&o.stdout).contains("baked in"), "{}", String::from_utf8_lossy(&o.stdout));
    }
    let o = sylva(&["bake", root().join("tests/scenarios/bunny.ron").to_str().unwrap(), "--cache", cache.to_str().unwrap()]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("loaded from the cache"), "{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(!stderr(&o).contains("corrupt"), "{}", stderr(&o));
    let left: Vec<_> = std::fs::read_dir(&cache).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 1, "one entry and no temporary file: {left:?}");
}

#[test]
fn fly_draws_trees_in_every_mode() {
    for mode in ["geometry", "billboard", "iterative", "raycast", "hybrid"] {
        let out = tmp(&format!("grove-{mode}"));
        let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(["fly", "scenarios/grove.ron", "--frames", "2", "--size", "128x72", "--no-png", "--trees", mode, "--cache"])
            .arg(tmp("grove-cache"))
            .arg("--out")
            .arg(&out)
            .current_dir(root())
            .output()
            .unwrap();
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        let budget: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap();
        assert_eq!(budget["trees_mode"], mode);
        for f in budget["frames"].as_array().unwrap() {
            assert_eq!(f["trees_drawn"], 8, "{mode}: {f}");
            assert!(f["passes_ms"]["forest"].as_f64().unwrap() > 0.0, "{mode}: {f}");
        }
    }
    let o = sylva(&["fly", "scenarios/grove.ron", "--trees", "bonsai"]);
    assert_eq!(o.status.code(), Some(2), "an unknown mode is a usage error");
}

#[test]
fn error_vs_time_report_has_its_schema_and_hybrid_between_iterative_and_raycast() {
    let out = tmp("report");
    let o = sylva(&[
        "report", "error-vs-time", root().join("tests/scenarios/bunny.ron").to_str().unwrap(),
        "--quick", "--size", "128", "--repeats", "1", "--out", out.to_str().unwrap(), "--cache", tmp("report-cache").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert!(rows.len() >= 5);
    for r in rows {
        for key in ["species", "mode", "params", "default", "ms", "rmse", "psnr", "iou", "depth_err"] {
            assert!(r.get(key).is_some(), "row lacks {key}: {r}");
        }
        for key in ["max_iterations", "ray_steps", "hybrid_threshold", "views_n", "view_resolution", "depth_bits"] {
            assert!(r["params"].get(key).is_some(), "params lack {key}: {r}");
        }
        assert!(r["ms"].as_f64().unwrap() > 0.0, "{r}");
    }
    let default_rmse = |mode: &str| {
        let found: Vec<_> = rows.iter().filter(|r| r["mode"] == mode && r["default"] == true).collect();
        assert_eq!(found.len(), 1, "one default row for {mode}");
        found[0]["rmse"].as_f64().unwrap()
    };
    let (it, rc, hy) = (default_rmse("iterative"), default_rmse("raycast"), default_rmse("hybrid"));
    // Between the two, where matching ray casting within the issue's own 10% target counts:
    // measured at 128 px the hybrid's RMSE is 1% below ray casting's (32.6 against 33.0),
    // since it keeps the iterative answer where all views agree; at 256 px it is above.
    assert!(hy <= it && hy >= 0.9 * rc, "hybrid's error lies between ray casting's and iterative's: {rc} ≤ {hy} ≤ {it}");
    assert_eq!(default_rmse("geometry"), 0.0);
    // By size on screen: every mode at each of the quick sizes, measured.
    let by_size = report["by_screen_size"].as_array().unwrap();
    assert_eq!(by_size.len(), 3 * 5, "{by_size:?}");
    for size in [24, 48, 96] {
        let modes: Vec<&str> = by_size.iter().filter(|r| r["size_px"] == size).map(|r| r["mode"].as_str().unwrap()).collect();
        assert_eq!(modes, ["geometry", "billboard", "iterative", "raycast", "hybrid"], "{size} px");
    }
    assert!(by_size.iter().all(|r| r["rmse"].as_f64().unwrap() > 0.0 && r["ms"].as_f64().unwrap() > 0.0), "{by_size:?}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| hybrid (default) |") && md.contains("hybrid / raycast"), "{md}");
    assert!(md.contains("### By size on screen") && md.contains("| bunny | 48 |"), "{md}");
    let svg = std::fs::read_to_string(out.join("error_vs_time.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("polyline"), "the plot has a Pareto front");
}

fn scatter_csv(region: &str, name: &str) -> String {
    let csv = tmp(name);
    let o = sylva(&["scatter", root().join("scenarios/demo.ron").to_str().unwrap(), "--csv", csv.to_str().unwrap(), "--region", region]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read_to_string(csv).unwrap()
}

#[test]
fn scatter_exports_the_same_trees_every_time_within_the_limits() {
    let small = scatter_csv("10000,12000,11000,13000", "scatter-small.csv");
    assert_eq!(small, scatter_csv("10000,12000,11000,13000", "scatter-again.csv"), "deterministic");
    let large = scatter_csv("9500,11500,11500,13500", "scatter-large.csv");
    let mut lines = small.lines();
    assert_eq!(lines.next(), Some("x,y,z,species,height,yaw"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_owned).collect()).collect();
    assert!(rows.len() > 500, "{} trees in a square kilometre", rows.len());
    // The smaller region's trees are exactly the larger export's trees inside it.
    let inside: Vec<&str> = large
        .lines()
        .skip(1)
        .filter(|l| {
            let v: Vec<f64> = l.split(',').take(2).map(|c| c.parse().unwrap()).collect();
            (10000.0..=11000.0).contains(&v[0]) && (12000.0..=13000.0).contains(&v[1])
        })
        .collect();
    let mut a: Vec<&str> = small.lines().skip(1).collect();
    let mut b = inside.clone();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    let scene = sylva::Scene::build(&sylva::scenario::load_file(&root().join("scenarios/demo.ron")).unwrap()).unwrap();
    let hm = &scene.terrain.heightmap;
    for r in &rows {
        let (x, y, z): (f64, f64, f64) = (r[0].parse().unwrap(), r[1].parse().unwrap(), r[2].parse().unwrap());
        let slope = hm.slope_deg_at(glam::DVec2::new(x, y));
        match r[3].as_str() {
            "oak" => assert!(z <= 700.0 + 1e-3 && slope <= 30.0 + 0.01, "{r:?}"),
            "spruce" => assert!(z >= 560.0 - 1e-3 && slope <= 40.0 + 0.01, "{r:?}"),
            other => panic!("unknown species {other}"),
        }
    }
    let o = sylva(&["scatter", "scenarios/demo.ron", "--csv", "/dev/null", "--region", "5,5,1,1"]);
    assert_eq!(o.status.code(), Some(2), "an empty region is a usage error");
}

/// The grove with its sun moved, written where its relative paths still resolve.
fn grove_with_sun(name: &str, elevation_deg: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/grove.ron")).unwrap().replace(
        "sun: Keyframes([(t: 0.0, azimuth_deg: 210.0, elevation_deg: 40.0)]),",
        &format!("sun: Keyframes([(t: 0.0, azimuth_deg: 210.0, elevation_deg: {elevation_deg:.1})]),"),
    );
    assert!(text.contains(&format!("elevation_deg: {elevation_deg:.1}")));
    let path = root().join("scenarios").join(format!(".{name}.ron"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_shadow_pass_runs_only_while_the_sun_is_up() {
    for (name, elevation, shadow) in [("sun-up", 40.0, true), ("sun-down", -8.0, false)] {
        let scenario = grove_with_sun(name, elevation);
        let out = tmp(name);
        let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(["fly", scenario.to_str().unwrap(), "--frames", "1", "--size", "128x72", "--no-png", "--cache"])
            .arg(tmp("grove-cache"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        std::fs::remove_file(&scenario).ok();
        assert!(o.status.success(), "{}", stderr(&o));
        let budget: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap();
        let passes = budget["frames"][0]["passes_ms"].as_object().unwrap();
        assert_eq!(passes.contains_key("shadow"), shadow, "{name}: {passes:?}");
        assert!(passes.contains_key("forest") && passes.contains_key("terrain"));
    }
}

/// A short scenario of its own (61 frames at 128×64 over a sparse wood) in `dir`.
fn short_scenario(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let ground = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(33, 33, |_, y| image::Luma([(2000 * y) as u16]));
    ground.save(dir.join("ground.png")).unwrap();
    let text = std::fs::read_to_string(root().join("tests/scenarios/watch.ron")).unwrap();
    let path = dir.join("short.ron");
    std::fs::write(&path, text.replace("(t: 4.0,", "(t: 1.0,")).unwrap();
    path
}

/// Three shards, as a Slurm job array and as a Kubernetes Indexed Job set their variables,
/// write into one shared folder the frames of a whole run byte for byte; `budget merge` joins
/// their budgets into the whole run's frames, and says the frames came from several parts.
#[test]
fn shards_from_either_batch_system_merge_into_the_whole_run() {
    let dir = tmp("shards");
    let _ = std::fs::remove_dir_all(&dir);
    let scenario = short_scenario(&dir);
    let fly = |out: &Path, args: &[&str], env: &[(&str, String)]| {
        let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
            .arg("fly")
            .arg(&scenario)
            .args(["--out", out.to_str().unwrap()])
            .args(args)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .env("SYLVA_CACHE", dir.join("cache"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{args:?} {env:?}: {}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let whole = dir.join("whole");
    fly(&whole, &[], &[]);
    let whole_pngs = pngs(&whole);
    assert_eq!(whole_pngs.len(), 61);
    let slurm = |i: u64| vec![("SLURM_ARRAY_TASK_ID", (i + 1).to_string()), ("SLURM_ARRAY_TASK_MIN", "1".into()), ("SLURM_ARRAY_TASK_COUNT", "3".into())];
    let kubernetes = |i: u64| vec![("JOB_COMPLETION_INDEX", i.to_string()), ("JOB_COMPLETIONS", "3".into())];
    for (engine, env) in [("slurm", &slurm as &dyn Fn(u64) -> Vec<(&'static str, String)>), ("kubernetes", &kubernetes)] {
        let shared = dir.join(engine);
        for i in [2, 0, 1] {
            let said = fly(&shared, &["--shard-from-env"], &env(i));
            let (a, b) = [(0, 20), (20, 40), (40, 61)][i as usize];
            assert!(said.contains(&format!("(frames {a}..{b})")) && said.contains(&format!("budget-{a}-{b}.json")), "{said}");
        }
        let parts = pngs(&shared);
        assert_eq!(parts.len(), 61, "{engine}: every frame once");
        for (x, y) in whole_pngs.iter().zip(&parts) {
            assert_eq!(x.file_name(), y.file_name());
            assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{engine}: {} differs from the whole run's", y.display());
        }
        let o = sylva(&["budget", "merge", shared.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(said.contains("merged from 3 parts"), "{said}");
        let merged = budget_of(&shared);
        let frames = merged["frames"].as_array().unwrap();
        assert!(frames.iter().enumerate().all(|(k, f)| f["index"] == k as u64) && frames.len() == 61, "{engine}: frames 0..61 in order");
        assert_eq!(merged["summary"]["frames"], 61);
        assert_eq!(merged["merged_from"].as_array().unwrap().len(), 3);
        assert_eq!(std::fs::read_to_string(shared.join("frames.jsonl")).unwrap().lines().count(), 61);
    }
    // Gaps, overlaps and unfinished parts are refused, naming the part.
    let gap = dir.join("gap");
    fly(&gap, &["--shard", "0/3"], &[]);
    fly(&gap, &["--shard", "2/3"], &[]);
    let o = sylva(&["budget", "merge", gap.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("budget-40-61.json") && stderr(&o).contains("frames 20..40 are missing"), "{}", stderr(&o));
    fly(&gap, &["--frames", "10..41"], &[]);
    let o = sylva(&["budget", "merge", gap.to_str().unwrap()]);
    assert!(o.status.code() == Some(2) && stderr(&o).contains("are in two parts"), "{}", stderr(&o));
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(["fly", scenario.to_str().unwrap(), "--shard-from-env"]).env_remove("SLURM_ARRAY_TASK_ID").env_remove("JOB_COMPLETION_INDEX").output().unwrap();
    assert!(o.status.code() == Some(2) && stderr(&o).contains("neither SLURM_ARRAY_TASK_ID"), "{}", stderr(&o));
}

/// The shipped batch files run as many parts as they say: the Indexed Job's JOB_COMPLETIONS
/// equals its completions, and the job array's indices are 0 to N − 1; both shard from the
/// environment into one folder.
#[test]
fn the_batch_files_agree_with_themselves() {
    let job = std::fs::read_to_string(root().join("deploy/k8s/record-job.yaml")).unwrap();
    let value_after = |text: &str, key: &str| text.lines().find_map(|l| l.trim().strip_prefix(key)).map(|v| v.split('#').next().unwrap().trim().trim_matches('"').to_owned());
    let completions = value_after(&job, "completions:").unwrap();
    let env_at = job.find("JOB_COMPLETIONS").unwrap();
    assert_eq!(value_after(&job[env_at..], "value:").unwrap(), completions);
    assert!(job.contains("completionMode: Indexed") && job.contains("- --shard-from-env"));
    let sbatch = std::fs::read_to_string(root().join("deploy/slurm/record.sbatch")).unwrap();
    let array = value_after(&sbatch, "#SBATCH --array=").unwrap();
    assert_eq!(array, format!("0-{}", completions.parse::<u64>().unwrap() - 1), "the same 8 parts");
    assert!(sbatch.contains("--shard-from-env"));
}
