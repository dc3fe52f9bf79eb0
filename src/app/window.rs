//! A window to draw into: its surface and depth target on a device that can present to it,
//! and egui's input and painting on top. What is drawn is the viewer's business.

use crate::gpu::{self, GpuContext, GpuError};
use crate::render::DepthTarget;
use std::sync::Arc;
use winit::window::Window;

/// The font of the panel (DejaVu Sans Mono, assets/fonts/, Bitstream Vera licence).
const PANEL_FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");

/// A window with its GPU surface and egui.
pub struct WindowGpu {
    /// The window.
    pub window: Arc<Window>,
    /// Device, queue and adapter.
    pub ctx: GpuContext,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    depth: DepthTarget,
    /// egui's context (cheap to clone).
    pub egui: egui::Context,
    egui_input: egui_winit::State,
    egui_painter: egui_wgpu::Renderer,
}

/// One acquired frame of the window.
pub struct WindowFrame {
    texture: wgpu::SurfaceTexture,
    /// The colour target.
    pub color: wgpu::TextureView,
}

impl WindowGpu {
    /// Opens a device for `window` (see `gpu::create_for_window`) and configures its surface
    /// in an sRGB format; `vsync` waits for the display between frames.
    pub fn new(window: Arc<Window>, adapter: Option<&str>, vsync: bool) -> Result<Self, GpuError> {
        let (ctx, surface) = gpu::create_for_window(window.clone(), adapter)?;
        let caps = surface.get_capabilities(&ctx.adapter);
        // The renderer writes linear colour and relies on an sRGB target to encode it.
        let format = caps.formats.iter().copied().find(wgpu::TextureFormat::is_srgb).or(caps.formats.first().copied()).ok_or_else(|| GpuError::Surface {
            message: "the surface offers no format".into(),
        })?;
        let size = window.inner_size();
        // Copies out of the frame make screenshots; not every surface allows them.
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | (caps.usages & wgpu::TextureUsages::COPY_SRC);
        let config = wgpu::SurfaceConfiguration {
            usage,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: if vsync { wgpu::PresentMode::AutoVsync } else { wgpu::PresentMode::AutoNoVsync },
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&ctx.device, &config);
        let depth = DepthTarget::new(&ctx.device, (config.width, config.height));
        let egui = egui::Context::default();
        let mut fonts = egui::FontDefinitions::empty();
        fonts.font_data.insert("panel".into(), Arc::new(egui::FontData::from_static(PANEL_FONT)));
        for family in [egui::FontFamily::Proportional, egui::FontFamily::Monospace] {
            fonts.families.insert(family, vec!["panel".into()]);
        }
        egui.set_fonts(fonts);
        let max_side = ctx.device.limits().max_texture_dimension_2d as usize;
        let egui_input = egui_winit::State::new(egui.clone(), egui::ViewportId::ROOT, &window, Some(window.scale_factor() as f32), None, Some(max_side));
        let egui_painter = egui_wgpu::Renderer::new(&ctx.device, format, egui_wgpu::RendererOptions::default());
        Ok(WindowGpu { window, ctx, surface, config, depth, egui, egui_input, egui_painter })
    }

    /// The colour format of the frames.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.config.format
    }

    /// The frame size, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    /// The depth target of the frame size.
    pub fn depth(&self) -> &DepthTarget {
        &self.depth
    }

    /// Follows a new window size.
    pub fn resize(&mut self, width: u32, height: u32) {
        if width == 0 || height == 0 {
            return;
        }
        self.config.width = width;
        self.config.height = height;
        self.surface.configure(&self.ctx.device, &self.config);
        self.depth = DepthTarget::new(&self.ctx.device, (width, height));
    }

    /// Hands a window event to egui; true if egui used it (then the 3D view should not).
    pub fn egui_event(&mut self, event: &winit::event::WindowEvent) -> bool {
        self.egui_input.on_window_event(&self.window, event).consumed
    }

    /// The next frame to draw into, or `None` to skip this one (the surface was resized or
    /// lost, and is configured again).
    pub fn begin_frame(&mut self) -> Option<WindowFrame> {
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return None,
            _ => {
                self.surface.configure(&self.ctx.device, &self.config);
                return None;
            }
        };
        let color = texture.texture.create_view(&Default::default());
        Some(WindowFrame { texture, color })
    }

    /// Runs `ui` for this frame and records egui's drawing over `frame`.
    pub fn paint_ui(&mut self, encoder: &mut wgpu::CommandEncoder, frame: &WindowFrame, ui: impl FnMut(&mut egui::Ui)) {
        let input = self.egui_input.take_egui_input(&self.window);
        let output = self.egui.run_ui(input, ui);
        self.egui_input.handle_platform_output(&self.window, output.platform_output);
        let triangles = self.egui.tessellate(output.shapes, output.pixels_per_point);
        let screen = egui_wgpu::ScreenDescriptor { size_in_pixels: [self.config.width, self.config.height], pixels_per_point: output.pixels_per_point };
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        for (id, deltas) in &output.textures_delta.set {
            for delta in deltas {
                self.egui_painter.update_texture(device, queue, *id, delta);
            }
        }
        let extra = self.egui_painter.update_buffers(device, queue, encoder, &triangles, &screen);
        if !extra.is_empty() {
            queue.submit(extra);
        }
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("ui"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &frame.color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        self.egui_painter.render(&mut pass.forget_lifetime(), &triangles, &screen);
        for id in &output.textures_delta.free {
            self.egui_painter.free_texture(id);
        }
    }

    /// Records a copy of `frame` for [`WindowGpu::read_copy`], if the surface allows copies.
    pub fn copy_frame(&self, encoder: &mut wgpu::CommandEncoder, frame: &WindowFrame) -> Option<(wgpu::Buffer, u32)> {
        if !self.config.usage.contains(wgpu::TextureUsages::COPY_SRC) {
            return None;
        }
        let (w, h) = self.size();
        let padded_row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("screenshot"),
            size: u64::from(padded_row) * u64::from(h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            frame.texture.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo { buffer: &buffer, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded_row), rows_per_image: None } },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
        Some((buffer, padded_row))
    }

    /// The frame copied by [`WindowGpu::copy_frame`] as RGBA (after the copy was submitted).
    pub fn read_copy(&self, buffer: &wgpu::Buffer, padded_row: u32) -> image::RgbaImage {
        let (w, h) = self.size();
        let mut pixels = gpu::read_rows(&self.ctx.device, buffer, padded_row, w * 4, h);
        if matches!(self.config.format, wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb) {
            for px in pixels.chunks_exact_mut(4) {
                px.swap(0, 2);
            }
        }
        image::RgbaImage::from_raw(w, h, pixels).expect("buffer matches the frame size")
    }

    /// Shows `frame` in the window.
    pub fn present(&self, frame: WindowFrame) {
        self.window.pre_present_notify();
        self.ctx.queue.present(frame.texture);
    }
}
