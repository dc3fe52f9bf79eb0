//! The sun's shadow maps: orthographic depth views from the sun of the terrain and the trees
//! around the camera, which the terrain and the trees sample for V(P_l) (Fang et al. eq. 10).
//!
//! Each cascade has two layers: the one sampled, and the one its successor is drawn into
//! (see `shadow_cache`). Maps sit on whole steps of the sun's frame, so shadows do not crawl
//! as the camera moves, and their texels are fixed to the world, wrapping around the
//! texture's edges (see `shadow_job`): the sampler repeats.

/// Texels per side of the shadow map.
pub const SHADOW_SIZE: u32 = 1024;
/// Format of the shadow map (depth 0 nearest the sun).
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Cascades: a fine map near the camera inside a coarse one spanning the forest.
pub const CASCADES: usize = 2;

/// Frames a refresh of each cascade's map is spread over, a band a frame: near, far.
pub const REFRESH_BANDS: [u32; CASCADES] = [12, 16];

/// Array layers: two per cascade, cascade k's are 2k and 2k + 1.
pub const LAYERS: usize = 2 * CASCADES;

/// The shadow maps (two array layers per cascade), their sampler, and a 1×1 stand-in bound
/// while the maps are being drawn (or when there is no sun).
pub struct ShadowMap {
    /// Each layer, a render target of a shadow pass.
    pub layers: [wgpu::TextureView; LAYERS],
    /// The array of cascades, as the shaders sample it.
    pub view: wgpu::TextureView,
    /// A 1×1 array, cleared to "lit".
    pub blank: wgpu::TextureView,
    /// Comparison sampler for percentage-closer filtering, repeating across the edges.
    pub sampler: wgpu::Sampler,
    /// Writes "lit" (depth 1) over the scissor rectangle: the texels a scrolled map gains.
    clear: wgpu::RenderPipeline,
    /// Bytes of the maps and the stand-in.
    pub bytes: u64,
}

impl ShadowMap {
    /// Creates the map (the blank map is cleared to 1, far, on `queue`'s next submission).
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Self {
        let texture = |label, size| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: LAYERS as u32 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: SHADOW_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
        };
        let map = texture("shadow map", SHADOW_SIZE);
        let blank = texture("no shadow", 1);
        let layer = |t: &wgpu::Texture, k: u32| {
            t.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2),
                base_array_layer: k,
                array_layer_count: Some(1),
                ..Default::default()
            })
        };
        let array = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() });
        let mut encoder = device.create_command_encoder(&Default::default());
        for k in 0..LAYERS as u32 {
            encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("clear blank shadow map"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &layer(&blank, k),
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
        }
        queue.submit([encoder.finish()]);
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            ..Default::default()
        });
        let bytes = crate::gpu::texture_bytes(&map) + crate::gpu::texture_bytes(&blank);
        let clear = clear_pipeline(device);
        ShadowMap { layers: std::array::from_fn(|k| layer(&map, k as u32)), view: array(&map), blank: array(&blank), sampler, clear, bytes }
    }

    /// Clears the pass's scissor rectangle to "lit": a render pass can clear only a whole
    /// layer.
    pub fn clear_scissor(&self, pass: &mut crate::budget::ProbedPass<'_>) {
        pass.set_pipeline(&self.clear);
        pass.draw(0..3, 0..1);
    }
}

/// A triangle over the whole map at depth 1, written whatever was there: fixed-function work
/// with no fragment shader, so it costs about a memory fill.
const CLEAR_SHADER: &str = "
@vertex
fn vs_clear(@builtin(vertex_index) k: u32) -> @builtin(position) vec4<f32> {
    let corner = vec2<f32>(f32((k << 1u) & 2u), f32(k & 2u));
    return vec4<f32>(corner * 2.0 - 1.0, 1.0, 1.0);
}
";

fn clear_pipeline(device: &wgpu::Device) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("shadow clear"), source: wgpu::ShaderSource::Wgsl(CLEAR_SHADER.into()) });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("shadow clear"),
        layout: None,
        vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_clear"), compilation_options: Default::default(), buffers: &[] },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: SHADOW_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: None,
        multiview_mask: None,
        cache: None,
    })
}
