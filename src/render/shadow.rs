//! The sun's shadow map: an orthographic depth view from the sun of the terrain and the trees
//! around the camera, which the terrain and the trees sample for V(P_l) (Fang et al. eq. 10).
//!
//! The map is centred on the camera and snapped to whole texels in the sun's frame (from the
//! camera's f64 world position), so shadows do not crawl as the camera moves.

use super::FrameInput;
use crate::lightfield::views::view_basis;
use glam::{DMat4, DVec3};

/// Texels per side of the shadow map.
pub const SHADOW_SIZE: u32 = 1024;
/// Format of the shadow map (depth 0 nearest the sun).
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Cascades: a fine map near the camera inside a coarse one spanning the forest.
pub const CASCADES: usize = 2;

/// The shadow maps (one array layer per cascade), their sampler, and a 1×1 stand-in bound
/// while the maps are being drawn (or when there is no sun).
pub struct ShadowMap {
    /// Each cascade's layer, a render target of its shadow pass.
    pub layers: [wgpu::TextureView; CASCADES],
    /// The array of cascades, as the shaders sample it.
    pub view: wgpu::TextureView,
    /// A 1×1 array, cleared to "lit".
    pub blank: wgpu::TextureView,
    /// Comparison sampler for percentage-closer filtering.
    pub sampler: wgpu::Sampler,
    /// Bytes of the maps and the stand-in.
    pub bytes: u64,
}

impl ShadowMap {
    /// Creates the map (the blank map is cleared to 1, far, on `queue`'s next submission).
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Self {
        let texture = |label, size| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: CASCADES as u32 },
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
        for k in 0..CASCADES as u32 {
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
            ..Default::default()
        });
        let bytes = crate::gpu::texture_bytes(&map) + crate::gpu::texture_bytes(&blank);
        ShadowMap { layers: std::array::from_fn(|k| layer(&map, k as u32)), view: array(&map), blank: array(&blank), sampler, bytes }
    }
}

/// Camera-relative world → the sun's clip space, for a map of side `extent_m` metres around
/// the camera, depth [0, 1] from `depth_m` towards the sun to `depth_m` away from it.
pub fn shadow_view_proj(input: &FrameInput, extent_m: f64, depth_m: f64) -> DMat4 {
    let l = input.sun.direction();
    let basis = view_basis(DVec3::new(l.x, l.y, l.z.max(1e-3)).normalize());
    // Snap the camera to whole texels in the sun's frame: a moving camera moves the map in
    // texel steps, so shadow edges stay put.
    let texel = extent_m / f64::from(SHADOW_SIZE);
    let eye = input.camera.position;
    let (ex, ey) = (eye.dot(basis.right), eye.dot(basis.up));
    let (sx, sy) = ((ex / texel).round() * texel - ex, (ey / texel).round() * texel - ey);
    let view = DMat4::look_to_rh(basis.back * depth_m, -basis.back, basis.up);
    let half = extent_m * 0.5;
    let proj = DMat4::orthographic_rh(sx - half, sx + half, sy - half, sy + half, 0.0, 2.0 * depth_m);
    proj * view
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraPose;
    use crate::sun::SunPosition;

    fn input(position: DVec3, elevation: f64) -> FrameInput {
        FrameInput {
            camera: CameraPose { position, heading_deg: 0.0, pitch_deg: -10.0, roll_deg: 0.0 },
            fov_y_deg: 55.0,
            sim_time_s: 0.0,
            sun: SunPosition { azimuth_deg: 200.0, elevation_deg: elevation },
        }
    }

    #[test]
    fn the_map_covers_the_camera_and_points_at_the_sun() {
        let m = shadow_view_proj(&input(DVec3::new(1.0e5, 2.0e5, 900.0), 40.0), 2_000.0, 5_000.0);
        let centre = m.project_point3(DVec3::ZERO);
        assert!(centre.x.abs() < 0.01 && centre.y.abs() < 0.01 && (centre.z - 0.5).abs() < 1e-6, "{centre}");
        // A point towards the sun is nearer the sun: smaller depth.
        let l = SunPosition { azimuth_deg: 200.0, elevation_deg: 40.0 }.direction();
        assert!(m.project_point3(l * 100.0).z < centre.z);
        let corner = m.project_point3(DVec3::new(900.0, 0.0, 0.0));
        assert!(corner.x.abs() <= 1.0 && corner.y.abs() <= 1.0);
    }

    #[test]
    fn moving_by_less_than_a_texel_moves_the_map_in_whole_texels() {
        let a = shadow_view_proj(&input(DVec3::new(10.0, 20.0, 900.0), 40.0), 2_048.0, 5_000.0);
        let b = shadow_view_proj(&input(DVec3::new(10.3, 20.0, 900.0), 40.0), 2_048.0, 5_000.0);
        // The same world point (camera-relative coordinates differ by the camera's move).
        let (pa, pb) = (a.project_point3(DVec3::new(50.0, 60.0, 0.0)), b.project_point3(DVec3::new(49.7, 60.0, 0.0)));
        let texels = (pa - pb).truncate() * f64::from(SHADOW_SIZE) * 0.5;
        assert!((texels.x - texels.x.round()).abs() < 1e-6 && (texels.y - texels.y.round()).abs() < 1e-6, "{texels}");
    }

    #[test]
    fn a_sun_at_the_horizon_still_gives_a_finite_map() {
        let m = shadow_view_proj(&input(DVec3::ZERO, 0.0), 1_000.0, 3_000.0);
        assert!(m.is_finite());
    }
}
