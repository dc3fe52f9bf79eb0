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
    let dir = std::env::temp_dir().join(format!("sylva-watch-{name}-{}", std::process::id()));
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
