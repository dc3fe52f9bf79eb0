//! The sky pass: clears the colour target and paints the sky and the sun behind everything.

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
            depth_stencil: None,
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

    /// Records the pass into `encoder`: the sky over the whole viewport. Without a viewport
    /// the colour target is cleared first; with one, what lies outside it is left alone.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &super::RenderTargets<'_>,
        frame_bind_group: &wgpu::BindGroup,
        probe: Option<crate::budget::PassProbe<'_>>,
    ) -> crate::budget::PassWork {
        let color_attachments = [Some(wgpu::RenderPassColorAttachment {
            view: targets.color,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations { load: if targets.viewport.is_some() { wgpu::LoadOp::Load } else { wgpu::LoadOp::Clear(wgpu::Color::BLACK) }, store: wgpu::StoreOp::Store },
        })];
        let desc = wgpu::RenderPassDescriptor {
            label: Some("sky"),
            color_attachments: &color_attachments,
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        };
        let mut pass = crate::budget::ProbedPass::begin(encoder, desc, probe);
        targets.restrict(&mut pass);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, frame_bind_group, &[]);
        pass.draw(0..3, 0..1);
        pass.finish()
    }
}
