// Per-frame values shared by every pass: camera, sun and sky.
// Keep in sync with `FrameUniforms` in src/render/uniforms.rs.
struct Frame {
    // Camera-relative world position -> clip space (infinite far plane, reversed Z).
    view_proj: mat4x4<f32>,
    inv_view_proj: mat4x4<f32>,
    // xyz: unit vector towards the sun (x east, y north, z up).
    sun_dir: vec4<f32>,
    // Irradiance of the sun after the atmosphere, on a surface facing it.
    sun_irradiance: vec4<f32>,
    // Irradiance of the sky on a horizontal surface.
    sky_irradiance: vec4<f32>,
    sky_zenith: vec4<f32>,
    // Sky radiance at the horizon, also the colour of haze.
    sky_horizon: vec4<f32>,
    // Camera height in metres: heights arrive absolute and are made camera-relative here.
    camera_z: f32,
    exposure: f32,
    // 3.912 / visibility (Koschmieder).
    haze_per_m: f32,
    sim_time_s: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// Display-linear tone mapping; the sRGB target encodes it. Same as lighting::tonemap.
fn tonemap(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(1.0) - exp(-x * frame.exposure);
}

// Haze along a view ray, towards the horizon colour. Same as lighting::apply_haze.
fn apply_haze(radiance: vec3<f32>, distance: f32) -> vec3<f32> {
    let t = exp(-distance * frame.haze_per_m);
    return radiance * t + frame.sky_horizon.rgb * (1.0 - t);
}

// Shading shared by tree meshes and impostors, so that the impostors are compared with the
// mesh under the same light: foliage albedo seen by the sky through the crown's own
// self-occlusion δ, plus the sun on a horizontal surface. (Bruneton-Neyret's sun term with
// extinction through the crown arrives with the forest lighting.)
fn tree_radiance(albedo: vec3<f32>, occlusion: f32) -> vec3<f32> {
    let sun = frame.sun_irradiance.rgb * max(frame.sun_dir.z, 0.0);
    return albedo * occlusion * (frame.sky_irradiance.rgb + sun) / 3.14159265;
}
