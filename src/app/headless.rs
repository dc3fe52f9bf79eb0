//! Offscreen colour and depth targets with CPU read-back, for headless hosts and tests.

use crate::render::{RenderTargets, DEPTH_FORMAT};
use std::sync::mpsc;

/// Colour format of headless frames: 8-bit sRGB, as PNG files store them.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Offscreen targets of one size and a buffer to read the colour back.
pub struct HeadlessTarget {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    size: (u32, u32),
    /// Bytes per row in the read-back buffer: width × 4 rounded up to wgpu's 256-byte rule.
    padded_row: u32,
}

impl HeadlessTarget {
    /// Targets of `size` pixels.
    pub fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let extent = wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture("frame color", COLOR_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth = texture("frame depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let padded_row = (size.0 * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame readback"),
            size: u64::from(padded_row) * u64::from(size.1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        HeadlessTarget {
            color_view: color.create_view(&Default::default()),
            depth_view: depth.create_view(&Default::default()),
            color,
            readback,
            size,
            padded_row,
        }
    }

    /// The targets to render into.
    pub fn targets(&self) -> RenderTargets<'_> {
        RenderTargets { color: &self.color_view, depth: &self.depth_view, size: self.size }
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

    /// The last copied frame as an RGBA image. Waits for the GPU.
    pub fn read_image(&self, device: &wgpu::Device) -> image::RgbaImage {
        let slice = self.readback.slice(..);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
        let row = (self.size.0 * 4) as usize;
        let mut pixels = Vec::with_capacity(row * self.size.1 as usize);
        if let (Ok(Ok(())), Ok(view)) = (rx.recv(), slice.get_mapped_range()) {
            for r in view.chunks(self.padded_row as usize) {
                pixels.extend_from_slice(&r[..row]);
            }
        }
        self.readback.unmap();
        pixels.resize(row * self.size.1 as usize, 0);
        image::RgbaImage::from_raw(self.size.0, self.size.1, pixels).expect("buffer matches the image size")
    }
}
