//! The terrain's three pipelines: its depth in the camera's view and in the sun's (no
//! fragment shader), and the full-screen pass that lights the ground the camera's depth holds.

use super::terrain::ChunkInstance;
use super::{shaders::ShaderSet, DEPTH_FORMAT};

/// The terrain's pipelines.
pub struct TerrainPipelines {
    /// Depth only, into the camera's view.
    pub(super) depth: wgpu::RenderPipeline,
    /// Depth only, into the sun's shadow map.
    pub(super) shadow: wgpu::RenderPipeline,
    /// The full-screen pass that lights the ground the depth holds.
    pub(super) shade: wgpu::RenderPipeline,
}

impl TerrainPipelines {
    /// The depth pipelines of the camera's view and of the sun's, and the shading pipeline,
    /// for colour targets of `format`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        terrain_layout: &wgpu::BindGroupLayout,
        depth_layout: &wgpu::BindGroupLayout,
        format: wgpu::TextureFormat,
        shaders: &ShaderSet,
        canopy: bool,
        water: bool,
    ) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("terrain"),
            source: wgpu::ShaderSource::Wgsl(shaders.source("terrain").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("terrain depth"),
            bind_group_layouts: &[Some(frame_layout), Some(terrain_layout)],
            immediate_size: 0,
        });
        let template = [wgpu::VertexAttribute { format: wgpu::VertexFormat::Uint32x3, offset: 0, shader_location: 0 }];
        let instance = wgpu::vertex_attr_array![1 => Float32x2, 2 => Uint32x2, 3 => Float32];
        let buffers = [
            Some(wgpu::VertexBufferLayout { array_stride: 12, step_mode: wgpu::VertexStepMode::Vertex, attributes: &template }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<ChunkInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance,
            }),
        ];
        // The camera's depth culls back faces: the far sides of hills, hidden behind their near
        // sides, and skirts seen from inside their chunk (every template triangle faces
        // outwards, `ChunkLayout::template`); reversed Z. The sun's keeps both; depth 0 nearest
        // the sun.
        let depth = |label, cull_mode, format, depth_compare| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_depth"), compilation_options: Default::default(), buffers: &buffers },
                primitive: wgpu::PrimitiveState { cull_mode, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState::default(),
                // No fragment shader: llvmpipe only rasterises and tests depth.
                fragment: None,
                multiview_mask: None,
                cache: None,
            })
        };
        let view = depth("terrain depth", Some(wgpu::Face::Back), DEPTH_FORMAT, wgpu::CompareFunction::Greater);
        let sun = depth("terrain shadow", None, super::shadow::SHADOW_FORMAT, wgpu::CompareFunction::Less);
        let shade_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("terrain shade"),
            bind_group_layouts: &[Some(frame_layout), Some(terrain_layout), Some(depth_layout)],
            immediate_size: 0,
        });
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        let constants = [("CANOPY", flag(canopy)), ("WATER", flag(water))];
        let color_targets = [Some(wgpu::ColorTargetState::from(format))];
        let shade = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("terrain shade"),
            layout: Some(&shade_layout),
            vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_shade"), compilation_options: Default::default(), buffers: &[] },
            primitive: wgpu::PrimitiveState::default(),
            // The triangle lies on the far plane (0): it passes wherever the depth holds ground,
            // and writes nothing (the depth is bound for reading too).
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            // The canopy layer is compiled in only where a forest is on the map, and water only
            // where the terrain holds some: llvmpipe runs both sides of a branch, so a uniform
            // switch would cost every scene.
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_shade"),
                compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
                targets: &color_targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        TerrainPipelines { depth: view, shadow: sun, shade }
    }
}
