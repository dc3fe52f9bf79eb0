//! A small simulator host embedding sylva, as an integrator would.
//!
//! It owns its wgpu device, queue and offscreen target; it flies its own aircraft (a constant
//! speed, a coordinated turn that rolls in and out, integrated at a fixed timestep), not the
//! scenario's flythrough; and each frame it hands sylva one `FrameInput` per channel, drawing
//! two out-the-window channels (left and right, 30° either side of the nose) side by side into
//! one target through viewports. It reads sylva's per-pass GPU times through `GpuTimer`.
//!
//! ```sh
//! cargo run --release --example host_sim -- scenarios/demo.ron --frames 60 --size 320x180 --out out/host_sim
//! ```
//!
//! `--check` also renders each channel's pose alone, with renderers of its own, in two ways,
//! and fails unless both hold (`cargo test` runs it so):
//! - alone at the same place of a target of the window's size: byte for byte the channel (the
//!   channels do not disturb each other);
//! - alone in a target of the channel's size: within 2 levels, but for the few pixels on a
//!   triangle's edge whose coverage flips when the rasteriser draws at another window offset
//!   (at most 0.1 % of them).

use glam::DVec3;
use std::path::{Path, PathBuf};
use sylva::budget::GpuTimer;
use sylva::camera::CameraPose;
use sylva::render::{DepthTarget, RenderTargets};
use sylva::{FrameInput, Renderer, Scene};

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// The channels' headings off the nose, degrees, and their vertical field of view.
const CHANNELS: [f64; 2] = [-30.0, 30.0];
const CHANNEL_FOV_DEG: f64 = 40.0;

/// The host's aircraft: a point mass at constant speed in a coordinated turn.
#[derive(Debug, Clone, Copy)]
struct Aircraft {
    position: DVec3,
    speed_m_s: f64,
    heading_deg: f64,
    pitch_deg: f64,
    roll_deg: f64,
}

impl Aircraft {
    /// One step of `dt` seconds at time `t`: the bank follows a slow sine (±20°), the turn rate
    /// is a coordinated turn's, g·tan(bank)/v, and the position follows the velocity.
    fn step(&mut self, t: f64, dt: f64) {
        self.roll_deg = 20.0 * (t * 0.4).sin();
        let turn_deg_s = (9.81 * self.roll_deg.to_radians().tan() / self.speed_m_s).to_degrees();
        self.heading_deg = (self.heading_deg + turn_deg_s * dt).rem_euclid(360.0);
        let (h, p) = (self.heading_deg.to_radians(), self.pitch_deg.to_radians());
        self.position += DVec3::new(h.sin() * p.cos(), h.cos() * p.cos(), p.sin()) * self.speed_m_s * dt;
    }

    /// The pose of the channel `off_deg` right of the nose (its own eye point, level wings
    /// as the aircraft's).
    fn channel(&self, off_deg: f64) -> CameraPose {
        CameraPose { position: self.position, heading_deg: (self.heading_deg + off_deg).rem_euclid(360.0), pitch_deg: self.pitch_deg - 8.0, roll_deg: self.roll_deg }
    }
}

/// The host's own device, with what sylva needs (`sylva::gpu::REQUIRED_FEATURES`) and
/// timestamps when the adapter has them.
fn open_device() -> (wgpu::Device, wgpu::Queue, String) {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor { backends: wgpu::Backends::VULKAN, ..wgpu::InstanceDescriptor::new_without_display_handle_from_env() });
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("a Vulkan adapter (lavapipe: mesa-vulkan-drivers)");
    let features = sylva::gpu::REQUIRED_FEATURES | (adapter.features() & wgpu::Features::TIMESTAMP_QUERY);
    let desc = wgpu::DeviceDescriptor { label: Some("host"), required_features: features, required_limits: adapter.limits(), ..Default::default() };
    let (device, queue) = pollster::block_on(adapter.request_device(&desc)).expect("a device");
    (device, queue, adapter.get_info().name)
}

/// An offscreen colour target of the host's, with its read-back buffer.
struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    depth: DepthTarget,
    readback: wgpu::Buffer,
    size: (u32, u32),
}

impl Target {
    fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("host colour"),
            size: wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor { label: Some("host read-back"), size: u64::from(padded(size.0) * size.1), usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ, mapped_at_creation: false });
        Target { view: texture.create_view(&Default::default()), texture, depth: DepthTarget::new(device, size), readback, size }
    }

    fn targets(&self, viewport: Option<[u32; 4]>) -> RenderTargets<'_> {
        RenderTargets { color: &self.view, depth: &self.depth, size: self.size, viewport }
    }

    /// Copies the colour out and waits for it.
    fn read(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> image::RgbaImage {
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            self.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo { buffer: &self.readback, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded(self.size.0)), rows_per_image: None } },
            wgpu::Extent3d { width: self.size.0, height: self.size.1, depth_or_array_layers: 1 },
        );
        queue.submit([encoder.finish()]);
        let bytes = sylva::gpu::read_rows(device, &self.readback, padded(self.size.0), 4 * self.size.0, self.size.1);
        image::RgbaImage::from_raw(self.size.0, self.size.1, bytes).expect("whole rows")
    }
}

/// Bytes of a read-back row: 4 a pixel, padded to wgpu's 256.
fn padded(width: u32) -> u32 {
    (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// Per pixel of `a`, the largest channel difference from the rectangle of `b` at x = `x0`.
fn differences(a: &image::RgbaImage, ax0: u32, b: &image::RgbaImage, bx0: u32, w: u32) -> Vec<u8> {
    (0..a.height()).flat_map(|y| (0..w).map(move |x| (0..3).map(|c| a.get_pixel(ax0 + x, y)[c].abs_diff(b.get_pixel(bx0 + x, y)[c])).max().unwrap_or(0))).collect()
}

/// How a channel compares with its pose rendered alone.
#[derive(Debug, Clone, Copy, Default)]
struct ChannelCheck {
    /// Largest difference from the pose alone at the same place of a window-sized target.
    same_place_max: u8,
    /// Largest difference from the pose alone in a channel-sized target, and the share of
    /// pixels more than 2 levels off.
    own_target_max: u8,
    own_target_over_2: f64,
}

impl ChannelCheck {
    fn holds(&self) -> bool {
        self.same_place_max == 0 && self.own_target_over_2 <= 0.001
    }
}

struct Options {
    scenario: PathBuf,
    frames: u64,
    size: (u32, u32),
    out: Option<PathBuf>,
    check: bool,
}

/// Flies the host's aircraft for `opts.frames` frames; returns, per frame, how each channel
/// compares with its pose alone (empty without `check`).
fn run(opts: &Options) -> Vec<[ChannelCheck; 2]> {
    let (device, queue, adapter) = open_device();
    println!("host: adapter {adapter}");
    let scenario = sylva::scenario::load_file(&opts.scenario).unwrap_or_else(|e| panic!("{e}"));
    let scene = Scene::build(&scenario).unwrap_or_else(|e| panic!("{e}"));
    let cache = Path::new("cache/lightfields");
    let lightfields: Vec<_> = scene.species.iter().map(|s| sylva::lightfield::cook(&device, &queue, &s.name, &s.model, scene.bake, Some(cache)).0).collect();
    // A renderer per channel: each keeps its own view's streamed tiles and shadow maps.
    let mut channels: Vec<Renderer> = CHANNELS.iter().map(|_| Renderer::new(&device, &queue, &scene, &lightfields, FORMAT)).collect();
    // With --check, per channel: the pose alone at its place in a window-sized target, and
    // alone in a channel-sized one.
    let renderers = |n: usize| (0..n).map(|_| Renderer::new(&device, &queue, &scene, &lightfields, FORMAT)).collect::<Vec<_>>();
    let (mut same_place, mut own_target) = if opts.check { (renderers(2), renderers(2)) } else { (Vec::new(), Vec::new()) };
    let mut timers: Vec<Option<GpuTimer>> = CHANNELS.iter().map(|_| GpuTimer::new(&device, &queue)).collect();
    let (w, h) = opts.size;
    let window = Target::new(&device, (2 * w, h));
    let (wide, single) = (Target::new(&device, (2 * w, h)), Target::new(&device, (w, h)));
    let start = scene.frame_input(0).camera;
    let mut aircraft = Aircraft { position: start.position, speed_m_s: 120.0, heading_deg: start.heading_deg, pitch_deg: 0.0, roll_deg: 0.0 };
    let mut worst = Vec::new();
    for k in 0..opts.frames {
        let t = k as f64 * scene.dt_s;
        aircraft.step(t, scene.dt_s);
        let input = |off: f64| FrameInput { camera: aircraft.channel(off), fov_y_deg: CHANNEL_FOV_DEG, sim_time_s: t, sun: scene.sun.at(t, aircraft.position) };
        let mut encoder = device.create_command_encoder(&Default::default());
        for (c, off) in CHANNELS.iter().enumerate() {
            let timer = timers[c].as_mut();
            if let Some(t) = timer {
                t.begin_frame();
            }
            let viewport = Some([c as u32 * w, 0, w, h]);
            channels[c].render(&queue, &mut encoder, &scene, &input(*off), &window.targets(viewport), timers[c].as_mut());
            if let Some(t) = timers[c].as_ref() {
                t.resolve(&mut encoder);
            }
        }
        queue.submit([encoder.finish()]);
        let img = window.read(&device, &queue);
        let budget: Vec<String> = timers
            .iter()
            .enumerate()
            .map(|(c, t)| t.as_ref().map(|t| t.read(&device, &queue)).unwrap_or_default().iter().map(|(pass, ms)| format!("{}.{pass} {ms:.2}", ["left", "right"][c])).collect::<Vec<_>>().join(", "))
            .collect();
        println!("frame {k}: {}", budget.join("; "));
        if let Some(dir) = &opts.out {
            std::fs::create_dir_all(dir).expect("the output folder");
            img.save(dir.join(format!("frame_{k:05}.png"))).expect("a PNG");
        }
        if opts.check {
            let mut checks = [ChannelCheck::default(); 2];
            for (c, off) in CHANNELS.iter().enumerate() {
                let x0 = c as u32 * w;
                let mut encoder = device.create_command_encoder(&Default::default());
                same_place[c].render(&queue, &mut encoder, &scene, &input(*off), &wide.targets(Some([x0, 0, w, h])), None);
                own_target[c].render(&queue, &mut encoder, &scene, &input(*off), &single.targets(None), None);
                queue.submit([encoder.finish()]);
                let same = differences(&wide.read(&device, &queue), x0, &img, x0, w);
                let own = differences(&single.read(&device, &queue), 0, &img, x0, w);
                checks[c] = ChannelCheck {
                    same_place_max: same.iter().copied().max().unwrap_or(0),
                    own_target_max: own.iter().copied().max().unwrap_or(0),
                    own_target_over_2: own.iter().filter(|&&d| d > 2).count() as f64 / own.len() as f64,
                };
            }
            println!(
                "frame {k}: against the pose alone, at the same place {} and {} levels at most; in its own target {} and {} at most, {:.3} % and {:.3} % of pixels over 2",
                checks[0].same_place_max,
                checks[1].same_place_max,
                checks[0].own_target_max,
                checks[1].own_target_max,
                100.0 * checks[0].own_target_over_2,
                100.0 * checks[1].own_target_over_2
            );
            worst.push(checks);
        }
    }
    worst
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut opts = Options { scenario: PathBuf::from("scenarios/demo.ron"), frames: 60, size: (320, 180), out: None, check: false };
    let mut positional = true;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => opts.frames = args.next().and_then(|v| v.parse().ok()).expect("--frames N"),
            "--size" => opts.size = args.next().and_then(|v| v.split_once('x').and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))).expect("--size WxH"),
            "--out" => opts.out = args.next().map(PathBuf::from),
            "--check" => opts.check = true,
            s if positional && !s.starts_with("--") => {
                opts.scenario = PathBuf::from(s);
                positional = false;
            }
            other => panic!("unknown argument {other}"),
        }
    }
    let checks = run(&opts);
    if let Some(bad) = checks.iter().position(|c| !c.iter().all(ChannelCheck::holds)) {
        eprintln!("frame {bad}: a channel is not its pose alone: {:?}", checks[bad]);
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eight frames of two channels over the demo at 128×72 each: every channel is byte for
    /// byte its pose alone at the same place, and within 2 levels of it alone in its own target
    /// but for at most 0.1 % of edge pixels; and the aircraft turns as it banks.
    #[test]
    fn each_channel_is_the_single_view_of_its_pose() {
        let opts = Options { scenario: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/demo.ron"), frames: 8, size: (128, 72), out: None, check: true };
        let checks = run(&opts);
        assert_eq!(checks.len(), 8);
        assert!(checks.iter().all(|c| c.iter().all(ChannelCheck::holds)), "{checks:?}");
        let mut a = Aircraft { position: DVec3::ZERO, speed_m_s: 100.0, heading_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 };
        for k in 0..100 {
            a.step(1.0 + k as f64 * 0.01, 0.01);
        }
        assert!(a.heading_deg > 1.0 && a.heading_deg < 30.0, "banked right, it turns right: {}", a.heading_deg);
        assert!((a.position.length() - 100.0).abs() < 0.1, "{} m in a second at 100 m/s", a.position.length());
    }
}
