//! The calibration workload: a fixed full-screen pass (`shaders/calibration.wgsl`) into a
//! target of fixed size, timed on the GPU. `sylva bench` runs it between frames and divides
//! every pass's time by the nearest calibration time, so that times are in calibration
//! units: a slower machine, or a burst of load on this one, slows both alike.

use crate::budget::{GpuTimer, ProbedPass};

/// The workload's WGSL (built in: the calibration is not hot-reloaded, it is the unit).
pub const CALIBRATION_WGSL: &str = include_str!("../../shaders/calibration.wgsl");

/// Side of the target the workload fills, pixels (fixed: the unit must not follow `--size`).
pub const TARGET_SIZE: u32 = 512;
/// Side and layers of the noise texture it reads.
const NOISE_SIZE: u32 = 128;
const NOISE_LAYERS: u32 = 4;
const NOISE_MIPS: u32 = 3;
/// Runs per measurement; the median is kept (one run can land on a scheduler hiccup).
pub const REPEATS: usize = 3;

/// The workload on one device.
pub struct Calibration {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    target: wgpu::TextureView,
    timer: GpuTimer,
}

/// A deterministic hash noise byte for texel (x, y) of layer `layer`, level `level`.
fn noise_byte(x: u32, y: u32, layer: u32, level: u32, channel: u32) -> u8 {
    let mut h = x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77) ^ (layer << 20) ^ (level << 26) ^ (channel << 29);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h & 0xFF) as u8
}

impl Calibration {
    /// The workload, or `None` when the device has no timestamp queries (nothing to time).
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        let timer = GpuTimer::new(device, queue)?;
        let noise = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("calibration noise"),
            size: wgpu::Extent3d { width: NOISE_SIZE, height: NOISE_SIZE, depth_or_array_layers: NOISE_LAYERS },
            mip_level_count: NOISE_MIPS,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for level in 0..NOISE_MIPS {
            let side = NOISE_SIZE >> level;
            for layer in 0..NOISE_LAYERS {
                let bytes: Vec<u8> =
                    (0..side * side).flat_map(|i| (0..4).map(move |c| noise_byte(i % side, i / side, layer, level, c))).collect();
                queue.write_texture(
                    wgpu::TexelCopyTextureInfo { texture: &noise, mip_level: level, origin: wgpu::Origin3d { x: 0, y: 0, z: layer }, aspect: wgpu::TextureAspect::All },
                    &bytes,
                    wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * side), rows_per_image: None },
                    wgpu::Extent3d { width: side, height: side, depth_or_array_layers: 1 },
                );
            }
        }
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("calibration target"),
            size: wgpu::Extent3d { width: TARGET_SIZE, height: TARGET_SIZE, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("calibration"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("calibration.wgsl"),
            source: wgpu::ShaderSource::Wgsl(CALIBRATION_WGSL.into()),
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("calibration"),
            layout: None,
            vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), compilation_options: Default::default(), buffers: &[] },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::TextureFormat::Rgba8Unorm.into())],
            }),
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let noise_view = noise.create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("calibration"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&noise_view) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&sampler) },
            ],
        });
        Some(Calibration { pipeline, bind_group, target: target.create_view(&Default::default()), timer })
    }

    /// Runs the workload [`REPEATS`] times and returns the median GPU time, ms. Waits for the
    /// GPU (call it between frames, never inside one).
    pub fn measure(&mut self, device: &wgpu::Device, queue: &wgpu::Queue) -> f64 {
        let mut encoder = device.create_command_encoder(&Default::default());
        self.timer.begin_frame();
        for _ in 0..REPEATS {
            let attachments = [Some(wgpu::RenderPassColorAttachment {
                view: &self.target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
            })];
            let desc = wgpu::RenderPassDescriptor { label: Some("calibration"), color_attachments: &attachments, ..Default::default() };
            let mut pass = ProbedPass::begin(&mut encoder, desc, Some(self.timer.pass("calibration")));
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.draw(0..3, 0..1);
            let _ = pass.finish();
        }
        self.timer.resolve(&mut encoder);
        queue.submit([encoder.finish()]);
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
        let mut times: Vec<f64> = self.timer.read(device, queue).into_iter().map(|(_, ms)| ms).collect();
        super::stats::median(&mut times)
    }
}
