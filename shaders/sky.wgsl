// Sky: a full-screen triangle behind everything, with the sun's disc and glow.

@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> FullScreenOut {
    return full_screen_vertex(index);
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
        // Below the horizon (beyond the terrain): haze darkening towards the nadir.
        radiance = frame.sky_horizon.rgb * mix(1.0, 0.55, smoothstep(0.0, 0.4, -up));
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
