//! The per-frame uniform block shared by every pass, and how a `FrameInput` fills it.

use super::FrameInput;
use crate::lighting::{self, BASE_EXPOSURE};
use crate::scenario::RenderDesc;
use bytemuck::{Pod, Zeroable};
use glam::{DMat4, Vec3};

/// Near plane distance, metres. The far plane is at infinity (reversed Z), so depth precision
/// is best where it matters, and nothing is clipped before the draw distance.
pub const NEAR_M: f64 = 0.5;

/// Keep in sync with `Frame` in shaders/frame.inc.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniforms {
    pub view_proj: [[f32; 4]; 4],
    pub inv_view_proj: [[f32; 4]; 4],
    pub sun_dir: [f32; 4],
    pub sun_irradiance: [f32; 4],
    pub sky_irradiance: [f32; 4],
    pub sky_zenith: [f32; 4],
    pub sky_horizon: [f32; 4],
    pub camera_z: f32,
    pub exposure: f32,
    pub haze_per_m: f32,
    pub sim_time_s: f32,
    pub tree_light: [f32; 4],
    pub shadow_view_proj: [[f32; 4]; 4],
    pub shadow_far_view_proj: [[f32; 4]; 4],
    pub shadow: [f32; 4],
    pub shadow_layers: [f32; 4],
    pub shadow_near_region: [f32; 4],
    pub shadow_far_region: [f32; 4],
    /// The picture's top left pixel in the target (its viewport's): dithers are fixed to the
    /// picture, so a view in a viewport is the picture it is alone.
    pub pixel_origin: [f32; 4],
}

fn vec4(v: Vec3) -> [f32; 4] {
    [v.x, v.y, v.z, 0.0]
}

/// Camera-relative view × projection for the GPU (infinite far plane, reversed Z).
pub fn view_proj(input: &FrameInput, aspect: f64) -> DMat4 {
    let proj = DMat4::perspective_infinite_reverse_rh(input.fov_y_deg.to_radians(), aspect, NEAR_M);
    proj * input.camera.view_from_camera_relative()
}

/// Camera-relative view × projection with a far plane at `far`, depth in [0, 1]: the volume
/// culling uses.
pub fn culling_view_proj(input: &FrameInput, aspect: f64, far: f64) -> DMat4 {
    let proj = DMat4::perspective_rh(input.fov_y_deg.to_radians(), aspect, NEAR_M, far);
    proj * input.camera.view_from_camera_relative()
}

impl FrameUniforms {
    /// The uniforms for one frame of `size` pixels.
    pub fn new(input: &FrameInput, settings: &RenderDesc, size: (u32, u32)) -> Self {
        let aspect = f64::from(size.0) / f64::from(size.1);
        let vp = view_proj(input, aspect);
        let light = lighting::lighting(&input.sun);
        FrameUniforms {
            view_proj: vp.as_mat4().to_cols_array_2d(),
            inv_view_proj: vp.inverse().as_mat4().to_cols_array_2d(),
            sun_dir: vec4(light.sun_dir),
            sun_irradiance: vec4(light.sun_irradiance),
            sky_irradiance: vec4(light.sky_irradiance),
            sky_zenith: vec4(light.sky_zenith),
            sky_horizon: vec4(light.sky_horizon),
            camera_z: input.camera.position.z as f32,
            exposure: BASE_EXPOSURE * settings.exposure as f32,
            haze_per_m: (3.912 / settings.visibility_m) as f32,
            sim_time_s: input.sim_time_s as f32,
            tree_light: [settings.tree_light.tau as f32, settings.tree_light.hot_spot_a1 as f32, settings.tree_light.hot_spot_a2 as f32, 0.0],
            shadow_view_proj: glam::Mat4::IDENTITY.to_cols_array_2d(),
            shadow_far_view_proj: glam::Mat4::IDENTITY.to_cols_array_2d(),
            shadow: [0.0; 4],
            shadow_layers: [-1.0; 4],
            shadow_near_region: [0.0; 4],
            shadow_far_region: [0.0; 4],
            pixel_origin: [0.0; 4],
        }
    }
}
