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
    /// Camera-relative world to clip space (reversed Z).
    pub view_proj: [[f32; 4]; 4],
    /// Its inverse: clip space back to camera-relative world.
    pub inv_view_proj: [[f32; 4]; 4],
    /// Unit direction towards the sun (xyz).
    pub sun_dir: [f32; 4],
    /// Sun irradiance on a surface facing it, after the atmosphere (rgb).
    pub sun_irradiance: [f32; 4],
    /// Sky irradiance on a horizontal surface (rgb).
    pub sky_irradiance: [f32; 4],
    /// Sky radiance at the zenith (rgb).
    pub sky_zenith: [f32; 4],
    /// Sky radiance at the horizon (rgb).
    pub sky_horizon: [f32; 4],
    /// The camera's world height, metres.
    pub camera_z: f32,
    /// Exposure applied before tone mapping.
    pub exposure: f32,
    /// Haze extinction per metre (Koschmieder, from the visibility).
    pub haze_per_m: f32,
    /// Simulation time, seconds.
    pub sim_time_s: f32,
    /// The trees' light: τ and the hot spot's two parameters (see `scenario::TreeLightDesc`).
    pub tree_light: [f32; 4],
    /// The near shadow map's projection.
    pub shadow_view_proj: [[f32; 4]; 4],
    /// The far shadow map's projection.
    pub shadow_far_view_proj: [[f32; 4]; 4],
    /// 1 with shadows on, the near map's depth bias, 1 / the map's side in texels, the far map's bias.
    pub shadow: [f32; 4],
    /// The texture layer each cascade samples (near, far); −1 with shadows off.
    pub shadow_layers: [f32; 4],
    /// Where the near map is sampled: its centre in map coordinates, and the half sides where it
    /// starts to fade to the far map and where it ends.
    pub shadow_near_region: [f32; 4],
    /// The same for the far map, fading to no shadow.
    pub shadow_far_region: [f32; 4],
    /// The picture's top left pixel in the target (its viewport's): dithers are fixed to the
    /// picture, so a view in a viewport is the picture it is alone.
    pub pixel_origin: [f32; 4],
    /// The haze's height profile: 1 / its scale height (x) and the height where the extinction
    /// is `haze_per_m` (y, the terrain's lowest), metres.
    pub haze: [f32; 4],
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
    /// `haze_base_m`: the height where the haze is as thick as `settings.visibility_m` says (the
    /// terrain's lowest, `Scene::height_range_m`'s first).
    pub fn new(input: &FrameInput, settings: &RenderDesc, size: (u32, u32), haze_base_m: f64) -> Self {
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
            haze: [(1.0 / settings.haze_height_m) as f32, haze_base_m as f32, 0.0, 0.0],
        }
    }
}
