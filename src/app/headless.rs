//! Offscreen colour and depth targets with CPU read-back, for headless hosts and tests.

use crate::render::{DepthTarget, RenderTargets};

/// Colour format of headless frames: 8-bit sRGB, as PNG files store them.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Offscreen targets of one size and a buffer to read the colour back.
pub struct HeadlessTarget {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth: DepthTarget,
    readback: wgpu::Buffer,
    depth_readback: wgpu::Buffer,
    size: (u32, u32),
    /// Bytes per row in the read-back buffer: width × 4 rounded up to wgpu's 256-byte rule.
    padded_row: u32,
}

impl HeadlessTarget {
    /// Targets of `size` pixels.
    pub fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let color = crate::render::frame_texture(device, "frame color", size, COLOR_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth = DepthTarget::new(device, size);
        let padded_row = (size.0 * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame readback"),
            size: u64::from(padded_row) * u64::from(size.1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let depth_readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth readback"),
            size: u64::from(padded_row) * u64::from(size.1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        HeadlessTarget {
            color_view: color.create_view(&Default::default()),
            color,
            depth,
            readback,
            depth_readback,
            size,
            padded_row,
        }
    }

    /// The targets to render into.
    pub fn targets(&self) -> RenderTargets<'_> {
        RenderTargets { color: &self.color_view, depth: &self.depth, size: self.size, viewport: None }
    }

    /// Records the copy of the colour target into the read-back buffer.
    pub fn copy_to_readback(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_buffer(
            self.color.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: None },
            },
            wgpu::Extent3d { width: self.size.0, height: self.size.1, depth_or_array_layers: 1 },
        );
    }

    /// Records a pass that clears colour to transparent black, depth to 0 (far) and the
    /// stencil to 0.
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("clear"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: self.depth.view(),
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Store }),
                stencil_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0), store: wgpu::StoreOp::Store }),
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
    }

    /// Records the copy of the depth target into its read-back buffer.
    pub fn copy_depth_to_readback(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture: self.depth.texture(), mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::DepthOnly },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.depth_readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: None },
            },
            wgpu::Extent3d { width: self.size.0, height: self.size.1, depth_or_array_layers: 1 },
        );
    }

    /// The last copied depth: reversed-Z values, 0 where nothing was drawn. Waits for the GPU.
    pub fn read_depth(&self, device: &wgpu::Device) -> Vec<f32> {
        let bytes = crate::gpu::read_rows(device, &self.depth_readback, self.padded_row, self.size.0 * 4, self.size.1);
        bytemuck::cast_slice(&bytes).to_vec()
    }

    /// The last copied frame as an RGBA image. Waits for the GPU.
    pub fn read_image(&self, device: &wgpu::Device) -> image::RgbaImage {
        let pixels = crate::gpu::read_rows(device, &self.readback, self.padded_row, self.size.0 * 4, self.size.1);
        image::RgbaImage::from_raw(self.size.0, self.size.1, pixels).expect("buffer matches the image size")
    }
}
