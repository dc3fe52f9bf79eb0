// Sky: a full-screen triangle behind everything, with the sun's disc and glow.

@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> FullScreenOut {
    return full_screen_vertex(index);
}

// What a view ray below the horizon that missed the terrain sees (it left the heightmap's
// rectangle, or the eye is outside it): the land goes on, flat and open, at the terrain's
// lowest height (the haze's base, frame.haze.y), lit by the sun unshadowed and by the sky and
// seen through the haze, so that from high up the map's edge is a change of ground, not a
// wall of sky. An eye below that height sees the haze darkening towards the nadir.
fn beyond_the_map(dir: vec3<f32>) -> vec3<f32> {
    let above = frame.camera_z - frame.haze.y;
    // A ray that grazes the plane ends far out, where the haze has taken all of the ground.
    let rel = dir * (max(above, 0.0) / max(-dir.z, 1e-4));
    let ground = MEADOW_ALBEDO * (frame.sun_irradiance.rgb * max(frame.sun_dir.z, 0.0) + frame.sky_irradiance.rgb) / 3.14159265;
    let below = frame.sky_horizon.rgb * mix(1.0, 0.55, smoothstep(0.0, 0.4, -dir.z));
    // A select, not a branch, on the uniform eye height (see UNIFORM_BRANCHES).
    return select(below, apply_haze(ground, rel), above > 0.0);
}

// cos of the sun's angular radius (0.27 degrees, drawn a little larger to stay visible).
const SUN_DISC_COS: f32 = 0.99996;

@fragment
fn fs_main(in: FullScreenOut) -> @location(0) vec4<f32> {
    // Any depth in (0, 1] lies on the view ray (reversed Z: 1 is the near plane).
    let p = frame.inv_view_proj * vec4<f32>(in.ndc, 1.0, 1.0);
    let dir = normalize(p.xyz / p.w);
    let up = dir.z;
    var radiance: vec3<f32>;
    if (up >= 0.0) {
        radiance = sky_radiance(up);
    } else {
        radiance = beyond_the_map(dir);
    }
    // clamp: a dot product of unit vectors can exceed 1 by rounding.
    let mu = clamp(dot(dir, frame.sun_dir.xyz), -1.0, 1.0);
    let toward = max(mu, 0.0);
    let glow = 0.015 * pow(toward, 8.0) + 0.2 * pow(toward, 400.0);
    radiance += frame.sun_irradiance.rgb * glow;
    if (mu > SUN_DISC_COS && up > -0.01) {
        radiance += frame.sun_irradiance.rgb * 50.0;
    }
    return vec4<f32>(tonemap(radiance), 1.0);
}
