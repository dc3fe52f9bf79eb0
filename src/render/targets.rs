//! The host's targets for a frame (colour, and the depth and stencil the renderer shares
//! between its passes), and how a pass over them begins.

use crate::budget::{PassProbe, ProbedPass};

/// Depth format the renderer expects of the host's depth target (reversed Z: clear to 0). Its
/// stencil marks the pixels the distant billboards cover, per species, for their deferred
/// light (`forest_light`); a device needs [`wgpu::Features::DEPTH32FLOAT_STENCIL8`] for it.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32FloatStencil8;

/// The frame's depth and stencil: a [`DEPTH_FORMAT`] texture and two views of it, one for
/// attaching (both aspects) and one of its depth alone, which the deferred passes sample.
pub struct DepthTarget {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    depth_only: wgpu::TextureView,
}

/// A texture of one level and one layer, `size` pixels, of the kind a frame draws into.
pub(crate) fn frame_texture(device: &wgpu::Device, label: &str, size: (u32, u32), format: wgpu::TextureFormat, usage: wgpu::TextureUsages) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

impl DepthTarget {
    /// A depth target of `size` pixels, which can also be copied from (read back).
    pub fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC;
        DepthTarget::from_texture(frame_texture(device, "frame depth", (size.0.max(1), size.1.max(1)), DEPTH_FORMAT, usage))
    }

    /// Wraps a host's own texture.
    ///
    /// # Panics
    /// If it is not of [`DEPTH_FORMAT`] or lacks `RENDER_ATTACHMENT` or `TEXTURE_BINDING`
    /// (a host's programming error).
    pub fn from_texture(texture: wgpu::Texture) -> Self {
        assert_eq!(texture.format(), DEPTH_FORMAT, "the depth target must be of sylva::render::DEPTH_FORMAT");
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        assert!(texture.usage().contains(usage), "the depth target needs RENDER_ATTACHMENT and TEXTURE_BINDING");
        let view = texture.create_view(&Default::default());
        let depth_only = texture.create_view(&wgpu::TextureViewDescriptor { aspect: wgpu::TextureAspect::DepthOnly, ..Default::default() });
        DepthTarget { texture, view, depth_only }
    }

    /// The texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// The view to attach (depth and stencil).
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// The view of the depth alone, to sample.
    pub(crate) fn depth_only(&self) -> &wgpu::TextureView {
        &self.depth_only
    }
}

/// The host's targets for one frame.
pub struct RenderTargets<'a> {
    /// Colour target, of the format the renderer was created for.
    pub color: &'a wgpu::TextureView,
    /// Depth and stencil, same size (the terrain's light and the distant billboards' read
    /// the depth their first passes wrote).
    pub depth: &'a DepthTarget,
    /// Size of both, pixels.
    pub size: (u32, u32),
    /// The rectangle to draw in, pixels (x, y from the top left, width, height), inside
    /// `size`; `None`: all of it. Hosts with several views in one frame, or a panel beside
    /// the view, draw each view in its own rectangle.
    pub viewport: Option<[u32; 4]>,
}

impl RenderTargets<'_> {
    /// The size of the picture drawn: the viewport's, or the targets'.
    pub fn view_size(&self) -> (u32, u32) {
        self.viewport.map_or(self.size, |[_, _, w, h]| (w, h))
    }

    /// Limits `pass` to the viewport, if there is one.
    pub(super) fn restrict(&self, pass: &mut wgpu::RenderPass<'_>) {
        if let Some([x, y, w, h]) = self.viewport {
            pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
            pass.set_scissor_rect(x, y, w, h);
        }
    }
}

/// How a scene pass uses the depth target: `None` for either aspect leaves it read-only, so
/// that the pass may also sample the depth.
#[derive(Default)]
pub(crate) struct DepthUse {
    pub depth: Option<wgpu::LoadOp<f32>>,
    pub stencil: Option<wgpu::LoadOp<u32>>,
}

/// Begins a pass that draws over the frame's colour (loaded), and over `extra` as a second
/// colour target when given (loaded), with the depth target as `depth` says, in the
/// viewport, measured by `probe`.
pub(crate) fn begin_scene_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    targets: &RenderTargets<'_>,
    depth: DepthUse,
    extra: Option<&wgpu::TextureView>,
    probe: Option<PassProbe<'_>>,
) -> ProbedPass<'e> {
    let attach = |view| Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
    });
    let mut color_attachments = vec![attach(targets.color)];
    color_attachments.extend(extra.map(attach));
    let desc = wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &color_attachments,
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: targets.depth.view(),
            depth_ops: depth.depth.map(|load| wgpu::Operations { load, store: wgpu::StoreOp::Store }),
            stencil_ops: depth.stencil.map(|load| wgpu::Operations { load, store: wgpu::StoreOp::Store }),
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    };
    let mut pass = ProbedPass::begin(encoder, desc, probe);
    targets.restrict(&mut pass);
    pass
}
