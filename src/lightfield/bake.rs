//! Cooking a light field: render a model from every view of the layout (orthographic, inside
//! its bounding sphere) into colour + coverage and depth + self-occlusion, and read them back.
//!
//! The result is plain bytes (see `cache`), served to the GPU by `LightFieldTextures`.

use super::views::ViewLayout;
use crate::forest::{Bounds, TreeModel, TreeVertex};
use bytemuck::{Pod, Zeroable};
use half::f16;
use wgpu::util::DeviceExt;

/// Colour format of a baked view: sRGB albedo, alpha = coverage.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Data format of a baked view: (depth in [0, 1] along the view axis, self-occlusion δ).
pub const DATA_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg16Float;

/// What a bake is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BakeSettings {
    /// The views.
    pub layout: ViewLayout,
    /// Texels per view side.
    pub resolution: u32,
    /// Depth bits kept: 16 (half float) or 8 (quantised to 1/255).
    pub depth_bits: u32,
}

/// A cooked light field: every view's level-0 texels.
#[derive(Debug, Clone, PartialEq)]
pub struct LightFieldBake {
    /// How it was baked.
    pub settings: BakeSettings,
    /// The sphere the views frame, in model units.
    pub bounds: Bounds,
    /// RGBA8 sRGB texels, views × resolution² × 4, view after view, rows top first.
    pub color: Vec<u8>,
    /// (depth, δ) half floats, views × resolution² × 2.
    pub data: Vec<u16>,
}

impl LightFieldBake {
    /// A light field of five views of one empty texel each: what a species drawn as geometry
    /// with no bake binds in a light field's place (its meshes then find the sun's path in the
    /// shadow map and never read these texels: `PATH_FROM_MAP` in shaders/tree_mesh.wgsl).
    pub fn blank() -> Self {
        let settings = BakeSettings { layout: ViewLayout { n: 1 }, resolution: 1, depth_bits: 16 };
        let views = settings.layout.count() as usize;
        LightFieldBake { settings, bounds: Bounds { center: glam::Vec3::ZERO, radius: 1.0 }, color: vec![0; 4 * views], data: vec![0; 2 * views] }
    }

    /// Bytes on the GPU including mipmaps (4/3 of level 0).
    pub fn texture_bytes(&self) -> u64 {
        ((self.color.len() + self.data.len() * 2) as u64 * 4).div_ceil(3)
    }
}

/// Keep in sync with `BakeView` in shaders/tree_mesh.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct BakeView {
    right: [f32; 4],
    up: [f32; 4],
    back: [f32; 4],
    sphere: [f32; 4],
}

/// Uniform offsets must be multiples of this on every adapter.
const UNIFORM_STRIDE: u64 = 256;

/// The model's vertex buffer layout (shared with the scene's geometry pipeline).
pub fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
    const ATTRIBUTES: [wgpu::VertexAttribute; 5] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2, 2 => Float32x3, 3 => Float32, 4 => Float32];
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<TreeVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &ATTRIBUTES,
    }
}

/// A model's vertex, index and texture resources on the GPU.
pub struct ModelBuffers {
    /// Vertices.
    pub vertices: wgpu::Buffer,
    /// Indices.
    pub indices: wgpu::Buffer,
    /// Index count.
    pub index_count: u32,
    /// Texture and sampler, group 1 of tree_mesh.wgsl.
    pub bind_group: wgpu::BindGroup,
}

/// The layout of group 1 of tree_mesh.wgsl: the model's texture and sampler.
pub fn model_bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("tree model"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    })
}

impl ModelBuffers {
    /// Uploads `model`.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, layout: &wgpu::BindGroupLayout, model: &TreeModel) -> Self {
        let init = |label, contents: &[u8], usage| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage });
        let size = wgpu::Extent3d { width: model.texture.width(), height: model.texture.height(), depth_or_array_layers: 1 };
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("tree model texture"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        queue.write_texture(
            texture.as_image_copy(),
            model.texture.as_raw(),
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * size.width), rows_per_image: None },
            size,
        );
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("tree model"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let view = texture.create_view(&Default::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("tree model"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&sampler) },
            ],
        });
        ModelBuffers {
            vertices: init("tree vertices", bytemuck::cast_slice(&model.vertices), wgpu::BufferUsages::VERTEX),
            indices: init("tree indices", bytemuck::cast_slice(&model.indices), wgpu::BufferUsages::INDEX),
            index_count: model.indices.len() as u32,
            bind_group,
        }
    }
}

/// Renders every view of `model` and reads them back.
pub fn bake(device: &wgpu::Device, queue: &wgpu::Queue, model: &TreeModel, settings: BakeSettings) -> LightFieldBake {
    let views = settings.layout.count();
    let res = settings.resolution;
    let bounds = model.bounds();
    let model_layout = model_bind_group_layout(device);
    let buffers = ModelBuffers::new(device, queue, &model_layout, model);
    let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("bake view"),
        entries: &[wgpu::BindGroupLayoutEntry {
            // Binding 1 of group 0: tree_mesh.wgsl's bake view (binding 0 is the scene's frame).
            binding: 1,
            visibility: wgpu::ShaderStages::VERTEX,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<BakeView>() as u64),
            },
            count: None,
        }],
    });
    let mut uniforms = vec![0u8; (UNIFORM_STRIDE * u64::from(views)) as usize];
    for v in 0..views {
        let b = settings.layout.basis(v);
        let c = bounds.center;
        let data = BakeView {
            right: [b.right.x as f32, b.right.y as f32, b.right.z as f32, 0.0],
            up: [b.up.x as f32, b.up.y as f32, b.up.z as f32, 0.0],
            back: [b.back.x as f32, b.back.y as f32, b.back.z as f32, 0.0],
            sphere: [c.x, c.y, c.z, bounds.radius],
        };
        let at = (UNIFORM_STRIDE * u64::from(v)) as usize;
        uniforms[at..at + std::mem::size_of::<BakeView>()].copy_from_slice(bytemuck::bytes_of(&data));
    }
    let uniform_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("bake views"),
        contents: &uniforms,
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let view_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("bake view"),
        layout: &view_layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 1,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &uniform_buffer,
                offset: 0,
                size: wgpu::BufferSize::new(std::mem::size_of::<BakeView>() as u64),
            }),
        }],
    });
    let pipeline = bake_pipeline(device, &model_layout, &view_layout);
    let target = |label, format| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: res, height: res, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        })
    };
    let color = target("bake colour", COLOR_FORMAT);
    let data = target("bake data", DATA_FORMAT);
    let depth = target("bake depth", wgpu::TextureFormat::Depth32Float);
    let (color_view, data_view, depth_view) =
        (color.create_view(&Default::default()), data.create_view(&Default::default()), depth.create_view(&Default::default()));
    // Both targets have 4 bytes per texel; rows padded to wgpu's copy alignment.
    let row = (4 * res).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let view_bytes = u64::from(row) * u64::from(res);
    let readback = |label| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: view_bytes * u64::from(views),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    };
    let (color_back, data_back) = (readback("bake colour readback"), readback("bake data readback"));
    let mut encoder = device.create_command_encoder(&Default::default());
    for v in 0..views {
        {
            let attachment = |view, clear| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store },
                })
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("bake view"),
                color_attachments: &[
                    attachment(&color_view, wgpu::Color::TRANSPARENT),
                    attachment(&data_view, wgpu::Color { r: 1.0, g: 1.0, b: 0.0, a: 0.0 }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &view_group, &[(UNIFORM_STRIDE * u64::from(v)) as u32]);
            pass.set_bind_group(1, &buffers.bind_group, &[]);
            pass.set_vertex_buffer(0, buffers.vertices.slice(..));
            pass.set_index_buffer(buffers.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..buffers.index_count, 0, 0..1);
        }
        for (texture, buffer) in [(&color, &color_back), (&data, &data_back)] {
            encoder.copy_texture_to_buffer(
                texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout { offset: view_bytes * u64::from(v), bytes_per_row: Some(row), rows_per_image: None },
                },
                wgpu::Extent3d { width: res, height: res, depth_or_array_layers: 1 },
            );
        }
    }
    queue.submit([encoder.finish()]);
    let color_bytes = crate::gpu::read_rows(device, &color_back, row, 4 * res, views * res);
    let data_bytes = crate::gpu::read_rows(device, &data_back, row, 4 * res, views * res);
    let mut data: Vec<u16> = bytemuck::cast_slice(&data_bytes).to_vec();
    if settings.depth_bits == 8 {
        for d in data.iter_mut().step_by(2) {
            let q = (f16::from_bits(*d).to_f32() * 255.0).round() / 255.0;
            *d = f16::from_f32(q).to_bits();
        }
    }
    LightFieldBake { settings, bounds, color: color_bytes, data }
}

fn bake_pipeline(device: &wgpu::Device, model_layout: &wgpu::BindGroupLayout, view_layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("tree mesh"),
        source: wgpu::ShaderSource::Wgsl(crate::render::shader_source("tree_mesh").into()),
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("bake"),
        bind_group_layouts: &[Some(view_layout), Some(model_layout)],
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("bake"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_bake"),
            compilation_options: Default::default(),
            buffers: &[Some(vertex_layout())],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_bake"),
            compilation_options: Default::default(),
            targets: &[Some(COLOR_FORMAT.into()), Some(DATA_FORMAT.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}
