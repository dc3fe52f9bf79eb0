//! A test bench for one tree: the tree alone, seen from a chosen direction, rendered by any
//! mode into transparent targets, with its colour, depth and GPU time read back.

use crate::app::headless::HeadlessTarget;
use crate::budget::GpuTimer;
use crate::camera::{CameraPath, CameraPose};
use crate::gpu::GpuContext;
use crate::lightfield::{BakeSettings, LightFieldBake};
use crate::render::{FrameInput, Renderer, NEAR_M};
use crate::scenario::{RenderDesc, SunKeyframe};
use crate::scene::{Scene, Species, Tree};
use crate::sun::{SunPath, SunPosition};
use crate::terrain::{Heightmap, Terrain};
use glam::{DVec2, DVec3};

/// Height of the bench tree, metres.
pub const TREE_HEIGHT_M: f64 = 10.0;
/// Camera distance from the tree's centre, in bounding radii.
pub const DISTANCE_RADII: f64 = 2.5;

/// The sun of every bench render: high in the south-west.
pub const SUN: SunPosition = SunPosition { azimuth_deg: 225.0, elevation_deg: 50.0 };

/// One render of the bench.
#[derive(Debug, Clone)]
pub struct Capture {
    /// Colour; alpha 0 where no tree was drawn.
    pub image: image::RgbaImage,
    /// Distance along the view axis, metres; 0 where no tree was drawn.
    pub depth_m: Vec<f32>,
    /// Median GPU time of the forest pass, ms.
    pub ms: f64,
}

/// A scene holding one tree of `species` at the origin on flat ground far below (the bench
/// never draws the ground).
pub fn bench_scene(species: &Species, bake: BakeSettings, render: RenderDesc) -> Scene {
    let hm = Heightmap::from_rows_north_first(1, 1, &[0.0], DVec2::splat(-1000.0), DVec2::splat(2000.0));
    Scene {
        name: format!("bench-{}", species.name),
        terrain: Terrain::from_heightmap(hm, 8),
        height_range_m: (0.0, 0.0),
        sun: SunPath::Keyframes(vec![SunKeyframe { t: 0.0, azimuth_deg: SUN.azimuth_deg, elevation_deg: SUN.elevation_deg }]),
        camera: CameraPath::from_keyframes(&[]),
        dt_s: 1.0 / 60.0,
        frame_count: 1,
        render,
        species: vec![species.clone()],
        trees: vec![Tree { species: 0, base: DVec3::ZERO, height: TREE_HEIGHT_M, yaw_deg: 0.0, spacing_m: -1.0, ground_normal: DVec3::Z }],
        forest: Vec::new(),
        bake,
    }
}

/// The frame input that sees the bench tree from `direction` (unit, from the tree towards the
/// eye), framed so that its bounding sphere fills the image.
pub fn view_from(scene: &Scene, direction: DVec3) -> FrameInput {
    let b = scene.species[0].model.bounds();
    let centre = b.center.as_dvec3() * TREE_HEIGHT_M;
    let radius = f64::from(b.radius) * TREE_HEIGHT_M;
    let eye = centre + direction.normalize() * radius * DISTANCE_RADII;
    FrameInput { camera: CameraPose::looking_at(eye, centre), fov_y_deg: (2.0 * half_fov_y()).to_degrees(), sim_time_s: 0.0, sun: SUN }
}

/// Half the bench's vertical field of view, radians: the sphere's half angle with a margin.
fn half_fov_y() -> f64 {
    (1.0 / DISTANCE_RADII).asin() * 1.08
}

/// Pixels across the bench tree's bounding sphere in a `side`-pixel image, measured as the
/// renderer's far switch measures a tree: 2·radius / (distance · pixel angle).
pub fn sphere_span_px(side: u32) -> f64 {
    f64::from(side) / (DISTANCE_RADII * half_fov_y().tan())
}

/// The image side at which the bench tree's sphere spans `span_px` pixels (`sphere_span_px`).
pub fn side_for_span(span_px: u32) -> u32 {
    (f64::from(span_px) * DISTANCE_RADII * half_fov_y().tan()).round() as u32
}

/// Offscreen targets and a timer for bench renders of one size.
pub struct Bench<'a> {
    ctx: &'a GpuContext,
    target: HeadlessTarget,
    timer: Option<GpuTimer>,
    size: u32,
}

impl<'a> Bench<'a> {
    /// A bench rendering `size`×`size` images.
    pub fn new(ctx: &'a GpuContext, size: u32) -> Self {
        Bench { ctx, target: HeadlessTarget::new(&ctx.device, (size, size)), timer: GpuTimer::new(&ctx.device, &ctx.queue), size }
    }

    /// A renderer for `scene` with `lightfields`.
    pub fn renderer(&self, scene: &Scene, lightfields: &[LightFieldBake]) -> Renderer {
        Renderer::new(&self.ctx.device, &self.ctx.queue, scene, lightfields, crate::app::headless::COLOR_FORMAT)
    }

    /// Renders the tree `repeats` times (≥ 1) and keeps the last image and the median time.
    pub fn capture(&mut self, renderer: &mut Renderer, scene: &Scene, input: &FrameInput, repeats: u32) -> Capture {
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        let mut times = Vec::new();
        for k in 0..repeats.max(1) {
            let mut encoder = device.create_command_encoder(&Default::default());
            self.target.clear(&mut encoder);
            if let Some(t) = self.timer.as_mut() {
                t.begin_frame();
            }
            renderer.render_forest(queue, &mut encoder, scene, input, &self.target.targets(), self.timer.as_mut());
            if let Some(t) = self.timer.as_ref() {
                t.resolve(&mut encoder);
            }
            let last = k + 1 == repeats.max(1);
            if last {
                self.target.copy_to_readback(&mut encoder);
                self.target.copy_depth_to_readback(&mut encoder);
            }
            queue.submit([encoder.finish()]);
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            times.push(self.timer.as_ref().map_or(0.0, |t| t.read(device, &self.ctx.queue).iter().map(|p| p.1).sum()));
        }
        times.sort_by(f64::total_cmp);
        let image = self.target.read_image(device);
        // Reversed Z with an infinite far plane: ndc = near / distance.
        let depth_m = self.target.read_depth(device).iter().map(|&z| if z > 0.0 { (NEAR_M / f64::from(z)) as f32 } else { 0.0 }).collect();
        Capture { image, depth_m, ms: times[times.len() / 2] }
    }

    /// Image side, pixels.
    pub fn size(&self) -> u32 {
        self.size
    }
}
