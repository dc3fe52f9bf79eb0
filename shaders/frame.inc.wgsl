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
    // Tree lighting: x τ (extinction per tree height), y hot spot a1, z hot spot a2.
    tree_light: vec4<f32>,
    // Camera-relative world -> the sun's near and far shadow cascades (orthographic, depth 0
    // nearest the sun).
    shadow_view_proj: mat4x4<f32>,
    shadow_far_view_proj: mat4x4<f32>,
    // x: 1 when the maps hold this frame's shadows, y: near depth bias, z: 1 / map size,
    // w: far depth bias.
    shadow: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(2) var shadow_map: texture_depth_2d_array;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

// The sun's visibility at camera-relative point `rel`: V of Fang et al. eq. 10, from the
// near cascade where it reaches, else the far one, with 3×3 percentage-closer filtering; 1
// outside both or without shadows.
fn sun_visibility(rel: vec3<f32>) -> f32 {
    if (frame.shadow.x < 0.5) {
        return 1.0;
    }
    var p = frame.shadow_view_proj * vec4<f32>(rel, 1.0);
    var layer = 0;
    var bias = frame.shadow.y;
    if (any(abs(p.xy) > vec2<f32>(0.95))) {
        p = frame.shadow_far_view_proj * vec4<f32>(rel, 1.0);
        layer = 1;
        bias = frame.shadow.w;
    }
    let uv = vec2<f32>(p.x * 0.5 + 0.5, 0.5 - p.y * 0.5);
    if (any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) || p.z > 1.0) {
        return 1.0;
    }
    var lit = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let offset = vec2<f32>(f32(dx), f32(dy)) * frame.shadow.z;
            lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + offset, layer, p.z - bias);
        }
    }
    return lit / 9.0;
}

// Display-linear tone mapping; the sRGB target encodes it. Same as lighting::tonemap.
fn tonemap(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(1.0) - exp(-x * frame.exposure);
}

// Haze along a view ray, towards the horizon colour. Same as lighting::apply_haze.
fn apply_haze(radiance: vec3<f32>, distance: f32) -> vec3<f32> {
    let t = exp(-distance * frame.haze_per_m);
    return radiance * t + frame.sky_horizon.rgb * (1.0 - t);
}

// Bruneton–Neyret lighting of a tree point (Fang et al. eq. 10–12; `visibility` is V(P_l),
// the sun seen from where its ray enters the crown), shared by tree meshes and impostors so that both are lit alike. The twin
// of lighting::tree_radiance (keep in sync): the sun through `path` tree heights of crown
// with the hot spot f(v, l), plus the sky through the self-occlusion δ, the neighbours
// (1 / (1 + d²/r²), r < 0: none) and the slope ((1 + n.z) / 2).
fn forest_radiance(albedo: vec3<f32>, occlusion: f32, path: f32, v_dot_l: f32, ground_nz: f32, depth_m: f32, spacing_m: f32, visibility: f32) -> vec3<f32> {
    let transmittance = exp(-max(frame.tree_light.x, 0.0) * max(path, 0.0));
    // clamp: a dot product of unit vectors can exceed 1 by rounding, where acos is NaN.
    let hot_spot = 1.0 - frame.tree_light.y * (1.0 - exp(-frame.tree_light.z * acos(clamp(v_dot_l, -1.0, 1.0))));
    var neighbours = 1.0;
    if (spacing_m >= 0.0) {
        let d = max(depth_m, 0.0);
        neighbours = 1.0 / (1.0 + d * d / max(spacing_m * spacing_m, 1e-12));
    }
    let slope = 0.5 * (1.0 + clamp(ground_nz, -1.0, 1.0));
    let sun = frame.sun_irradiance.rgb * (transmittance * hot_spot * visibility);
    let sky = frame.sky_irradiance.rgb * (occlusion * neighbours * slope);
    return albedo * (sun + sky) / 3.14159265;
}
