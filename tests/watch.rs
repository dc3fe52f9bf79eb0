//! `sylva watch` driven as an author uses it: start it, edit the scenario and the files it
//! references on disk, wait for each reload, and check the preview, the rebuilt set and that
//! the process survived everything.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// A 33×33 16-bit heightmap rising northwards by `rise` of the full range.
fn write_heightmap(path: &Path, rise: f64) {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(33, 33, |_, y| {
        image::Luma([(65535.0 * rise * f64::from(y) / 32.0) as u16])
    });
    // Write then rename, as an image editor saving in place would not: both must work, and
    // the scenario edits below already write in place.
    let tmp = path.with_extension("tmp.png");
    img.save(&tmp).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

struct Watcher {
    child: Child,
    lines: Receiver<String>,
    log: Vec<String>,
}

impl Watcher {
    fn start(dir: &Path) -> Watcher {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(["watch", "scene.ron", "--out", "out", "--exit-after", "600"])
            .current_dir(dir)
            .env("SYLVA_CACHE", dir.join("cache"))
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("sylva watch starts");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Watcher { child, lines, log: Vec::new() }
    }

    /// The next line that starts with `prefix`, within a minute.
    fn expect(&mut self, prefix: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            match self.lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(line) => {
                    self.log.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(RecvTimeoutError::Timeout) => panic!("no line {prefix:?} within a minute; log:\n{}", self.log.join("\n")),
                Err(RecvTimeoutError::Disconnected) => panic!("sylva watch exited; log:\n{}", self.log.join("\n")),
            }
        }
    }

    fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The rebuilt set of a reload line: "reload N ok: rebuilt A, B in X ms; …".
fn rebuilt(line: &str) -> Vec<String> {
    if line.contains(" ok: nothing changed") {
        return Vec::new();
    }
    let set = line.split("rebuilt ").nth(1).and_then(|r| r.split(" in ").next()).unwrap_or_else(|| panic!("no rebuilt set in {line:?}"));
    set.split(", ").map(str::to_owned).collect()
}

/// Saves `scenario` with `from` replaced by `to` (which must occur), in place.
fn edit(scenario: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(scenario).unwrap();
    assert!(text.contains(from), "{from:?} is in the scenario");
    std::fs::write(scenario, text.replacen(from, to, 1)).unwrap();
}

/// Saves by writing a new file and renaming it over the scenario, as many editors do.
fn edit_by_rename(scenario: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(scenario).unwrap();
    assert!(text.contains(from), "{from:?} is in the scenario");
    let tmp = scenario.with_file_name(".scene.ron.swp");
    std::fs::write(&tmp, text.replacen(from, to, 1)).unwrap();
    std::fs::rename(&tmp, scenario).unwrap();
}

fn preview(dir: &Path) -> Vec<u8> {
    image::open(dir.join("out/preview.png")).expect("the preview is a PNG").to_rgba8().into_raw()
}

fn scratch(name: &str) -> PathBuf {
    // Under cargo's own scratch folder, as the other tests' outputs: the system's temporary
    // folder kept one set of these per test run.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("watch-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn edits_reload_with_minimal_rebuilds_and_errors_keep_the_last_good_scene() {
    let dir = scratch("edits");
    let scenario = dir.join("scene.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/watch.ron"), &scenario).unwrap();
    write_heightmap(&dir.join("ground.png"), 1.0);
    let mut w = Watcher::start(&dir);
    w.expect("watching ");
    let mut before = preview(&dir);
    let step = |w: &mut Watcher, before: &mut Vec<u8>, what: &str, expect_rebuilt: &[&str], changes_preview: bool| {
        let line = w.expect("reload ");
        assert!(line.contains(" ok: "), "{what}: {line}");
        assert_eq!(rebuilt(&line), expect_rebuilt, "{what}: {line}");
        let now = preview(&dir);
        assert_eq!(now != *before, changes_preview, "{what}: the preview {} change", if changes_preview { "must" } else { "must not" });
        *before = now;
        assert!(w.alive(), "{what}: the watcher survives");
        eprintln!("{what}: {line}");
    };

    edit(&scenario, "09:00:00Z", "16:30:00Z");
    step(&mut w, &mut before, "sun time", &["uniforms"], true);

    edit_by_rename(&scenario, "density_per_ha: 6.0", "density_per_ha: 18.0");
    step(&mut w, &mut before, "density (saved by rename)", &["scatter"], true);

    // A typo with a sun edit in the same save: nothing of it may be applied.
    let good = std::fs::read_to_string(&scenario).unwrap();
    std::fs::write(&scenario, good.replace("density_per_ha: 18.0", "densty_per_ha: 18.0").replace("16:30:00Z", "12:00:00Z")).unwrap();
    let line = w.expect("reload ");
    assert!(line.contains("failed, keeping the last good scene"), "{line}");
    let line_no = good.lines().position(|l| l.contains("density_per_ha")).unwrap() + 1;
    assert!(line.contains(&format!("scene.ron:{line_no}:")), "the error names the file and line: {line}");
    assert!(line.contains("field `forest[0]"), "the error names the field: {line}");
    assert_eq!(preview(&dir), before, "a failed reload leaves the preview alone");
    assert!(w.alive(), "a typo does not stop the watcher");

    // The fix: the scene takes the sun edit that came with the typo.
    edit(&scenario, "densty_per_ha", "density_per_ha");
    step(&mut w, &mut before, "the typo fixed", &["uniforms"], true);

    edit(&scenario, "density_per_ha: 18.0", "density_per_ha: -3.0");
    let line = w.expect("reload ");
    assert!(line.contains("failed") && line.contains("field `forest[0].density_per_ha`"), "out of range: {line}");
    edit(&scenario, "density_per_ha: -3.0", "density_per_ha: 18.0");
    step(&mut w, &mut before, "the range fixed", &[], false);

    edit(&scenario, "seed: 11", "seed: 12");
    step(&mut w, &mut before, "species", &["bake oak"], true);

    write_heightmap(&dir.join("ground.png"), 0.3);
    step(&mut w, &mut before, "heightmap", &["terrain", "scatter", "placed trees"], true);

    edit(&scenario, "\"ground.png\"", "\"missing.png\"");
    let line = w.expect("reload ");
    assert!(line.contains("failed") && line.contains("terrain.heightmap") && line.contains("not found"), "missing file: {line}");
    assert!(w.alive(), "a missing file does not stop the watcher");
    edit(&scenario, "\"missing.png\"", "\"ground.png\"");
    step(&mut w, &mut before, "the file name fixed", &[], false);
    assert!(w.alive());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scenario_broken_from_the_start_exits_2() {
    let dir = scratch("broken");
    std::fs::write(dir.join("scene.ron"), "Scenario(terrain: (").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["watch", "scene.ron", "--exit-after", "5"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("scene.ron:1:"));
}

/// The next reload lines until the watcher has been quiet for `quiet` (at most two minutes).
fn reloads_until_quiet(w: &mut Watcher, quiet: Duration) -> Vec<String> {
    let (mut seen, deadline) = (Vec::new(), Instant::now() + Duration::from_secs(120));
    while Instant::now() < deadline {
        match w.lines.recv_timeout(quiet) {
            Ok(line) => {
                w.log.push(line.clone());
                if line.starts_with("reload ") {
                    seen.push(line);
                }
            }
            Err(RecvTimeoutError::Timeout) => return seen,
            Err(RecvTimeoutError::Disconnected) => panic!("sylva watch exited; log:\n{}", w.log.join("\n")),
        }
    }
    panic!("the watcher never went quiet; log:\n{}", w.log.join("\n"))
}

/// 320 random saves while `sylva watch` runs: edits in place and by rename, the file deleted
/// and written back, cut short, mistyped, the heightmap rewritten or cut short, and saves that
/// land while a changed species bakes, 0–40 ms apart. The watcher lives through all of them,
/// and after a last valid save its preview is byte for byte a fresh watcher's of the same
/// files (with a cache of its own, so that its light field is baked afresh too).
#[test]
fn three_hundred_random_saves_leave_the_watcher_alive_and_the_last_save_drawn() {
    use rand::{Rng, SeedableRng};
    let dir = scratch("torture");
    let scenario = dir.join("scene.ron");
    let original = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/watch.ron")).unwrap();
    std::fs::write(&scenario, &original).unwrap();
    let ground = dir.join("ground.png");
    write_heightmap(&ground, 1.0);
    let mut w = Watcher::start(&dir);
    w.expect("watching ");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    // A valid variant of the scenario: sun time, density and species seed drawn at random.
    let variant = |rng: &mut rand_pcg::Pcg64| {
        original
            .replace("09:00:00Z", &format!("{:02}:{:02}:00Z", rng.random_range(7..18), rng.random_range(0..60)))
            .replace("density_per_ha: 6.0", &format!("density_per_ha: {:.1}", rng.random_range(1.0..30.0)))
            .replace("seed: 11", &format!("seed: {}", rng.random_range(11..15)))
    };
    let mut kinds = [0usize; 8];
    for _ in 0..320 {
        let kind = rng.random_range(0..8);
        kinds[kind] += 1;
        match kind {
            0 => std::fs::write(&scenario, variant(&mut rng)).unwrap(),
            1 => {
                let tmp = dir.join(".scene.ron.swp");
                std::fs::write(&tmp, variant(&mut rng)).unwrap();
                std::fs::rename(&tmp, &scenario).unwrap();
            }
            2 => {
                let text = variant(&mut rng);
                std::fs::write(&scenario, &text.as_bytes()[..rng.random_range(0..text.len())]).unwrap();
            }
            3 => {
                let _ = std::fs::remove_file(&scenario);
                std::thread::sleep(Duration::from_millis(rng.random_range(0..150)));
                std::fs::write(&scenario, variant(&mut rng)).unwrap();
            }
            4 => {
                let mut bytes = variant(&mut rng).into_bytes();
                let at = rng.random_range(0..bytes.len());
                bytes[at] = b"(),:\"x9-"[rng.random_range(0..8)];
                std::fs::write(&scenario, bytes).unwrap();
            }
            5 => write_heightmap(&ground, rng.random_range(0.1..1.0)),
            6 => {
                let bytes = std::fs::read(&ground).unwrap();
                std::fs::write(&ground, &bytes[..rng.random_range(0..bytes.len().max(1)).min(bytes.len())]).unwrap();
            }
            _ => {
                // A species change starts a bake; the next save lands during it.
                let text = variant(&mut rng);
                std::fs::write(&scenario, text.replace("seed: 1", "seed: 2")).unwrap();
                std::thread::sleep(Duration::from_millis(rng.random_range(110..200)));
                std::fs::write(&scenario, variant(&mut rng)).unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(0..40)));
        assert!(w.alive(), "the watcher died; log:\n{}", w.log.join("\n"));
    }
    assert!(kinds.iter().all(|&k| k > 20), "every kind of save was made: {kinds:?}");
    // The last save: valid scenario and heightmap.
    let last = original.replace("09:00:00Z", "15:10:00Z").replace("density_per_ha: 6.0", "density_per_ha: 21.0").replace("seed: 11", "seed: 13");
    write_heightmap(&ground, 0.6);
    std::fs::write(&scenario, &last).unwrap();
    let during = reloads_until_quiet(&mut w, Duration::from_secs(4));
    let final_line = during.last().unwrap_or_else(|| panic!("no reload after the last save; log:\n{}", w.log.join("\n")));
    assert!(final_line.contains(" ok"), "the last save reloads: {final_line}");
    assert!(w.alive());
    let failed = w.log.iter().filter(|l| l.contains(" failed, keeping the last good scene")).count();
    let ok = w.log.iter().filter(|l| l.starts_with("reload ") && l.contains(" ok")).count();
    eprintln!("320 saves {kinds:?}: {ok} reloads ok, {failed} failed and kept the last good scene");
    assert!(failed > 20 && ok > 20, "{ok} ok, {failed} failed");
    let watched = preview(&dir);
    drop(w);

    let out = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["watch", "scene.ron", "--out", "fresh", "--exit-after", "0.001"])
        .current_dir(&dir)
        .env("SYLVA_CACHE", dir.join("fresh-cache"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fresh = image::open(dir.join("fresh/preview.png")).unwrap().to_rgba8().into_raw();
    assert!(watched == fresh, "after the last save the watcher draws what a fresh build of the same files draws");
    let _ = std::fs::remove_dir_all(&dir);
}
