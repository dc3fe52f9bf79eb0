//! `sylva view` in a real window, under Xvfb (which `.ci/run` installs): it draws its frames,
//! quits on `--frames` and `--exit-after`, saves a screenshot, and hot-reloads the scenario and
//! its shaders while it runs. Without a display and without Xvfb these tests fail: they never
//! skip.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// An X server of the test's own, on a display it picks itself (`-displayfd`): a display
/// number chosen here could meet the lock and socket a killed server left behind, where the
/// new server refuses to start and the old socket answers nothing.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        let mut child = Command::new("Xvfb")
            .args(["-displayfd", "1", "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb runs (Debian: apt-get install xvfb; .ci/run installs it)");
        // Xvfb writes its display number once it accepts connections.
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        let line = rx.recv_timeout(Duration::from_secs(10)).expect("Xvfb did not start within 10 s");
        let n: u32 = line.trim().parse().unwrap_or_else(|_| panic!("Xvfb did not start (it wrote {line:?})"));
        Xvfb { child, display: format!(":{n}") }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("viewer-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ground = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(33, 33, |_, y| image::Luma([(2000 * y) as u16]));
    ground.save(dir.join("ground.png")).unwrap();
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/watch.ron"), dir.join("scene.ron")).unwrap();
    dir
}

fn view(x: &Xvfb, dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
        .arg("view")
        .arg("scene.ron")
        .args(args)
        .current_dir(dir)
        .env("DISPLAY", &x.display)
        .env("SYLVA_CACHE", Path::new(env!("CARGO_TARGET_TMPDIR")).join("lightfields"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sylva view starts")
}

fn lines_of(child: &mut Child) -> Receiver<String> {
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn expect(lines: &Receiver<String>, log: &mut Vec<String>, prefix: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let line = lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .unwrap_or_else(|_| panic!("no line {prefix:?}; stdout:\n{}", log.join("\n")));
        log.push(line.clone());
        if line.starts_with(prefix) {
            return line;
        }
    }
}

fn finish(mut child: Child, log: &mut Vec<String>, lines: &Receiver<String>) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            log.extend(lines.try_iter());
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the viewer did not quit; stdout:\n{}", log.join("\n"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_viewer_draws_60_frames_quits_and_saves_a_screenshot() {
    let x = Xvfb::start();
    let dir = scratch("frames");
    let shot = dir.join("shot.png");
    let mut child = view(&x, &dir, &["--size", "640x360", "--frames", "60", "--no-vsync", "--no-shader-reload", "--screenshot", shot.to_str().unwrap()]);
    let lines = lines_of(&mut child);
    let mut log = Vec::new();
    let status = finish(child, &mut log, &lines);
    assert!(status.success(), "exit {status}; stdout:\n{}", log.join("\n"));
    let summary = log.iter().find(|l| l.starts_with("viewer: ")).unwrap_or_else(|| panic!("no summary in\n{}", log.join("\n")));
    assert!(summary.starts_with("viewer: 60 frames at 640×360"), "{summary}");
    let img = image::open(&shot).expect("the screenshot is a PNG").to_rgba8();
    assert_eq!(img.dimensions(), (640, 360));
    // The panel on the left is dark grey; the sky above the forest on the right is blue.
    let panel = img.get_pixel(5, 340);
    let sky = img.get_pixel(600, 5);
    assert!(panel[0] < 60 && panel[0].abs_diff(panel[2]) < 8, "panel {panel:?}");
    assert!(sky[2] > 150 && sky[2] > sky[0] + 20, "sky {sky:?}");
}

#[test]
fn the_viewer_reloads_scenario_and_shaders_and_keeps_running() {
    let x = Xvfb::start();
    let dir = scratch("reload");
    let shaders = dir.join("shaders");
    std::fs::create_dir_all(&shaders).unwrap();
    for name in sylva::render::ShaderSet::file_names() {
        std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders").join(name), shaders.join(name)).unwrap();
    }
    // What the user set: a tree mode, a time, paused. Reloads must leave all of it alone.
    let args = ["--size", "640x360", "--exit-after", "45", "--no-vsync", "--shaders", "shaders", "--trees", "billboard", "--time", "1.5", "--paused"];
    let mut child = view(&x, &dir, &args);
    let lines = lines_of(&mut child);
    let mut log = Vec::new();
    expect(&lines, &mut log, "adapter: ");
    // Let it draw a few frames first.
    std::thread::sleep(Duration::from_secs(3));
    let sky = shaders.join("sky.wgsl");
    let good = std::fs::read_to_string(&sky).unwrap();
    std::fs::write(&sky, good.replace("fn fs_main(", "fn fs_main((")).unwrap();
    let line = expect(&lines, &mut log, "shaders reload");
    assert!(line.starts_with("shaders reload failed"), "{line}");
    std::fs::write(&sky, &good).unwrap();
    let line = expect(&lines, &mut log, "shaders reload");
    assert!(line.starts_with("shaders reload ok"), "{line}");
    let scenario = dir.join("scene.ron");
    let text = std::fs::read_to_string(&scenario).unwrap();
    std::fs::write(&scenario, text.replace("density_per_ha: 6.0", "density_per_ha: 6.0,,")).unwrap();
    let line = expect(&lines, &mut log, "scenario reload");
    assert!(line.starts_with("scenario reload failed") && line.contains("scene.ron:"), "{line}");
    // A sun edit, and the scenario's own tree mode changed: the user's pick stays.
    std::fs::write(&scenario, text.replace("09:00:00Z", "17:00:00Z").replace("draw_distance_m: 1500.0)", "draw_distance_m: 1500.0, trees: Raycast)")).unwrap();
    let line = expect(&lines, &mut log, "scenario reload");
    assert!(line.starts_with("scenario reload ok: rebuilt uniforms"), "{line}");
    let kept = expect(&lines, &mut log, "kept: ");
    assert!(kept.contains("flythrough camera") && kept.contains("time 1.50 s paused") && kept.contains("trees billboard"), "{kept}");
    let status = finish(child, &mut log, &lines);
    assert!(status.success(), "exit {status}; stdout:\n{}", log.join("\n"));
    assert!(log.iter().any(|l| l.starts_with("viewer: ")), "{}", log.join("\n"));
}

/// The process's resident memory, KiB (Linux: VmRSS of /proc/PID/status).
fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// A soak of the viewer with reloads: 60 s of frames (thousands at 160×90) while the scenario
/// is saved every second, cycling a sun edit, a density edit (a new scatter) and a species
/// edit (a bake, or the cache's light field), 50 reloads or so. After 20 s, when every kind of
/// reload and every species variant has been seen, resident memory grows by under 1 %.
#[test]
fn the_viewer_holds_its_memory_through_a_minute_of_frames_and_reloads() {
    let x = Xvfb::start();
    let dir = scratch("soak");
    let scenario = dir.join("scene.ron");
    let original = std::fs::read_to_string(&scenario).unwrap();
    let mut child = view(&x, &dir, &["--size", "160x90", "--exit-after", "60", "--no-vsync", "--no-shader-reload", "--no-panel"]);
    let pid = child.id();
    let lines = lines_of(&mut child);
    let mut log = Vec::new();
    expect(&lines, &mut log, "adapter: ");
    let start = Instant::now();
    let (mut samples, mut saves) = (Vec::new(), 0u32);
    while start.elapsed() < Duration::from_secs(58) && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(500));
        if let Some(kib) = resident_kib(pid) {
            samples.push((start.elapsed().as_secs_f64(), kib));
        }
        if samples.len() % 2 == 0 {
            saves += 1;
            let text = match saves % 3 {
                0 => original.replace("09:00:00Z", &format!("{:02}:00:00Z", 8 + saves % 9)),
                1 => original.replace("density_per_ha: 6.0", &format!("density_per_ha: {}.0", 3 + saves % 5)),
                _ => original.replace("seed: 11", &format!("seed: {}", 11 + saves % 3)),
            };
            std::fs::write(&scenario, text).unwrap();
        }
    }
    let status = finish(child, &mut log, &lines);
    assert!(status.success(), "exit {status}; stdout:\n{}", log.join("\n"));
    let reloads = log.iter().filter(|l| l.starts_with("scenario reload ok")).count();
    let summary = log.iter().find(|l| l.starts_with("viewer: ")).unwrap_or_else(|| panic!("no summary in\n{}", log.join("\n")));
    let frames: u64 = summary["viewer: ".len()..].split(' ').next().unwrap().parse().unwrap();
    assert!(reloads >= 30 && frames >= 1000, "{reloads} reloads, {frames} frames: {summary}");
    let settled = samples.iter().find(|s| s.0 >= 20.0).expect("samples after 20 s").1;
    let most = samples.iter().filter(|s| s.0 >= 20.0).map(|s| s.1).max().unwrap();
    eprintln!("{frames} frames, {reloads} reloads: {settled} KiB at 20 s, at most {most} KiB after");
    assert!((most as f64) < settled as f64 * 1.01, "resident memory grew from {settled} KiB (20 s) to {most} KiB");
}
