//! Seeded, reproducible mutation fuzzing of what `sylva check` reads: scenario text, and the
//! files a scenario refers to (heightmap, mask, OBJ, MTL, texture and flight track) truncated or
//! corrupt.
//! Every case must come back as a scene or as an error (exit 2 on the command line): a panic,
//! or a case that takes more than 5 s, fails the test and is written to
//! `tests/bad_scenarios/fuzz/`, whose files are run again first on every later run.
//!
//! `SYLVA_FUZZ_SEED` and `SYLVA_FUZZ_CASES` change the seed and the number of text cases
//! (defaults 1 and 20,000).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use sylva::scenario::{load_file, load_str};
use sylva::Scene;

const HANG: Duration = Duration::from_secs(5);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn env_u64(key: &str, default: u64) -> u64 {
    std::env::var(key).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Runs `case` on a thread of its own: its value, or what it did wrong (it panicked, or it
/// did not finish within `HANG`, in which case the thread is left behind).
fn run_case<T: Send + 'static>(case: impl FnOnce() -> T + Send + 'static) -> Result<T, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(catch_unwind(AssertUnwindSafe(case)));
    });
    match rx.recv_timeout(HANG) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(panic)) => Err(format!("panicked: {}", panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default())),
        Err(_) => Err(format!("did not finish within {} s", HANG.as_secs())),
    }
}

/// Keeps a failing scenario text in `tests/bad_scenarios/fuzz/` and returns its path.
fn keep(name: &str, text: &str) -> PathBuf {
    let dir = root().join("tests/bad_scenarios/fuzz");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Values that test a field's limits.
const EDGE_NUMBERS: [&str; 12] = ["NaN", "inf", "-inf", "-1", "0", "0.0", "1e30", "-1e30", "1e-30", "65536", "4294967296", "99999999999999999999999"];
const PUNCTUATION: [&str; 9] = ["(", ")", "[", "]", ",", ":", "\"", "Some(", "//"];

/// One to three random edits of `text`: a byte flipped, a span deleted or doubled, a number
/// replaced by an edge value, a word replaced by another of the text, punctuation inserted,
/// the text cut short.
fn mutate(text: &str, rng: &mut Pcg64) -> String {
    let mut t = text.as_bytes().to_vec();
    for _ in 0..rng.random_range(1..=3) {
        if t.is_empty() {
            break;
        }
        let at = rng.random_range(0..t.len());
        let span = rng.random_range(1..=t.len().min(40).max(1));
        let end = (at + span).min(t.len());
        match rng.random_range(0..7) {
            0 => t[at] = rng.random(),
            1 => {
                t.drain(at..end);
            }
            2 => {
                let copy = t[at..end].to_vec();
                t.splice(at..at, copy);
            }
            3 => {
                // The number at or after `at`, replaced.
                if let Some(start) = t[at..].iter().position(u8::is_ascii_digit).map(|p| at + p) {
                    let stop = t[start..].iter().position(|b| !(b.is_ascii_digit() || *b == b'.' || *b == b'e')).map_or(t.len(), |p| start + p);
                    let value = EDGE_NUMBERS[rng.random_range(0..EDGE_NUMBERS.len())];
                    t.splice(start..stop, value.bytes());
                }
            }
            4 => {
                let words: Vec<&str> = text.split(|c: char| !c.is_ascii_alphanumeric() && c != '_').filter(|w| w.len() > 2).collect();
                if !words.is_empty() {
                    let word = words[rng.random_range(0..words.len())];
                    t.splice(at..at, word.bytes());
                }
            }
            5 => {
                let p = PUNCTUATION[rng.random_range(0..PUNCTUATION.len())];
                t.splice(at..at, p.bytes());
            }
            _ => t.truncate(at),
        }
    }
    String::from_utf8_lossy(&t).into_owned()
}

/// Every scenario of the repository, with its path (relative paths in it resolve from there).
fn corpus() -> Vec<(PathBuf, String)> {
    let mut files = Vec::new();
    for dir in ["scenarios", "scenarios/views", "tests/scenarios", "tests/bad_scenarios"] {
        let Ok(entries) = std::fs::read_dir(root().join(dir)) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "ron") {
                files.push((p.clone(), std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn kept_fuzz_cases_still_load_or_fail_cleanly() {
    let Ok(entries) = std::fs::read_dir(root().join("tests/bad_scenarios/fuzz")) else { return };
    for path in entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "ron")) {
        let file = path.clone();
        let outcome = run_case(move || {
            if let Ok(s) = load_file(&file) {
                let _ = Scene::build(&s);
            }
        });
        assert!(outcome.is_ok(), "{}: {}", path.display(), outcome.unwrap_err());
    }
}

#[test]
fn twenty_thousand_mutated_scenarios_load_or_fail_cleanly() {
    let seed = env_u64("SYLVA_FUZZ_SEED", 1);
    let cases = env_u64("SYLVA_FUZZ_CASES", 20_000);
    let corpus = corpus();
    assert!(corpus.len() >= 30, "{} scenarios to mutate", corpus.len());
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut ok, mut errors) = (0, 0);
    let start = Instant::now();
    for case in 0..cases {
        let (path, text) = &corpus[rng.random_range(0..corpus.len())];
        let mutated = mutate(text, &mut rng);
        let (owned, at) = (mutated.clone(), path.clone());
        match run_case(move || load_str(&owned, &at).is_ok()) {
            Ok(true) => ok += 1,
            Ok(false) => errors += 1,
            Err(why) => {
                let kept = keep(&format!("seed{seed}_case{case}"), &mutated);
                panic!("case {case} (seed {seed}, from {}) {why}; kept as {}", path.display(), kept.display());
            }
        }
    }
    println!("{cases} cases in {:.1} s: {ok} loaded, {errors} errors", start.elapsed().as_secs_f64());
    assert!(errors > cases / 2, "most mutations break a scenario: {errors} of {cases}");
    assert!(ok > 0, "some mutations keep it valid");
}

/// A scenario that refers to a heightmap, a mask, an OBJ with its MTL and texture and a flight
/// track, in a folder
/// of its own; returns its path and the referenced files.
fn referencing_scenario(dir: &Path) -> (PathBuf, Vec<PathBuf>) {
    std::fs::create_dir_all(dir).unwrap();
    let png = |name: &str, w: u32, h: u32, f: &dyn Fn(u32, u32) -> u8| {
        let img = image::GrayImage::from_fn(w, h, |x, y| image::Luma([f(x, y)]));
        img.save(dir.join(name)).unwrap();
        dir.join(name)
    };
    let mask = png("mask.png", 16, 16, &|x, _| if x < 8 { 255 } else { 0 });
    let tex = {
        let img = image::RgbImage::from_fn(8, 8, |x, y| image::Rgb([(x * 30) as u8, (y * 30) as u8, 90]));
        img.save(dir.join("bark.png")).unwrap();
        dir.join("bark.png")
    };
    let height = {
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(9, 9, |x, y| image::Luma([(x * 4000 + y * 1000) as u16]));
        img.save(dir.join("height.png")).unwrap();
        dir.join("height.png")
    };
    std::fs::write(dir.join("tree.mtl"), "newmtl bark\nKd 0.5 0.4 0.3\nmap_Kd bark.png\n").unwrap();
    let obj = "mtllib tree.mtl\nv 0 0 0\nv 1 0 0\nv 0 0 1\nv 0 1 1\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl bark\nf 1/1 2/2 3/3\nf 1/1 3/3 4/2\n";
    std::fs::write(dir.join("tree.obj"), obj).unwrap();
    let track = "t_s,lat_deg,lon_deg,alt_m,heading_deg,pitch_deg,roll_deg\n0,45.0005,7.005,175,0,-20,0\n0.5,45.0007,7.005,174,2,-20,1\n1.5,45.0010,7.005,172,4,-19,0\n";
    std::fs::write(dir.join("flight.csv"), track).unwrap();
    let scenario = r#"Scenario(
    terrain: (heightmap: "height.png", size_m: (800.0, 800.0), height_range_m: (0.0, 100.0), geo: (lat_deg: 45.0, lon_deg: 7.0)),
    sun: Geographic(start_utc: "2026-06-21T10:00:00Z"),
    flythrough: Track(path: "flight.csv"),
    species: [(name: "tree", height_m: 8.0, model: Mesh(path: "tree.obj"))],
    forest: [(species: "tree", density_per_ha: 20.0, seed: 1, mask: "mask.png")],
)"#;
    std::fs::write(dir.join("scene.ron"), scenario).unwrap();
    (dir.join("scene.ron"), vec![height, mask, dir.join("tree.obj"), dir.join("tree.mtl"), tex, dir.join("flight.csv")])
}

#[test]
fn corrupt_referenced_files_load_or_fail_cleanly() {
    let seed = env_u64("SYLVA_FUZZ_SEED", 1);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("fuzz-files-{seed}"));
    let (scenario, files) = referencing_scenario(&dir);
    let scene = load_file(&scenario).and_then(|s| Ok(Scene::build(&s).map(|_| ())));
    assert!(matches!(scene, Ok(Ok(()))), "the uncorrupted scenario builds: {scene:?}");
    let originals: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut ok, mut errors) = (0, 0);
    for case in 0..600 {
        let k = rng.random_range(0..files.len());
        let mut bytes = originals[k].clone();
        match rng.random_range(0..4) {
            0 => bytes.truncate(rng.random_range(0..bytes.len().max(1))),
            1 => {
                for _ in 0..rng.random_range(1..=8) {
                    let at = rng.random_range(0..bytes.len().max(1));
                    if let Some(b) = bytes.get_mut(at) {
                        *b = rng.random();
                    }
                }
            }
            2 => bytes = originals[(k + 1) % files.len()].clone(),
            _ => bytes.clear(),
        }
        std::fs::write(&files[k], &bytes).unwrap();
        let at = scenario.clone();
        match run_case(move || load_file(&at).ok().is_some_and(|s| Scene::build(&s).is_ok())) {
            Ok(true) => ok += 1,
            Ok(false) => errors += 1,
            Err(why) => panic!("case {case} (seed {seed}): {} corrupted: {why}", files[k].display()),
        }
        std::fs::write(&files[k], &originals[k]).unwrap();
    }
    println!("600 corrupt files: {ok} built, {errors} errors");
    assert!(errors > 100, "{errors} of 600 corruptions were refused");
}
