//! The sky pass, drawn last: the sky and the sun wherever the terrain and the trees left the
//! depth cleared (infinitely far), so that the pixels they cover cost the sky nothing.

use super::shaders::ShaderSet;

/// Sky pipeline; reads only the frame uniforms.
pub struct SkyPass {
    pipeline: wgpu::RenderPipeline,
}

impl SkyPass {
    /// Builds the pipeline for colour targets of `format`.
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout, format: wgpu::TextureFormat, shaders: &ShaderSet) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sky"),
            source: wgpu::ShaderSource::Wgsl(shaders.source("sky").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sky"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("sky"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            // At depth 0, the reversed-Z far plane: it passes only where the depth is still the
            // clear value, and llvmpipe skips every 4 × 4 stamp that is covered before shading.
            depth_stencil: Some(wgpu::DepthStencilState {
                format: super::DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::GreaterEqual),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        SkyPass { pipeline }
    }

    /// Records the pass into `encoder`: the sky over what the viewport left empty.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &super::RenderTargets<'_>,
        frame_bind_group: &wgpu::BindGroup,
        probe: Option<crate::budget::PassProbe<'_>>,
    ) -> crate::budget::PassWork {
        let mut pass = super::begin_scene_pass(encoder, "sky", targets, super::DepthUse { depth: Some(wgpu::LoadOp::Load), stencil: None }, None, probe);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, frame_bind_group, &[]);
        pass.draw(0..3, 0..1);
        pass.finish()
    }
}
