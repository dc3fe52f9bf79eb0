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
    // nearest the sun), in the clip space of their textures: the window a map holds starts
    // where it lies on the texture and runs past the edge where it wraps.
    shadow_view_proj: mat4x4<f32>,
    shadow_far_view_proj: mat4x4<f32>,
    // x: 1 when the maps hold this frame's shadows, y: near depth bias, z: 1 / map size,
    // w: far depth bias.
    shadow: vec4<f32>,
    // The array layer each cascade samples: x near (< 0: the near cascade is not used this
    // frame), y far.
    shadow_layers: vec4<f32>,
    // Where the near cascade is sampled, in its clip space: within (z, w) of (x, y) in the
    // larger coordinate, fading to the far cascade between z and w.
    shadow_near_region: vec4<f32>,
    // The same for the far cascade, fading to no shadow.
    shadow_far_region: vec4<f32>,
    // xy: the picture's top left pixel in the target (its viewport's).
    pixel_origin: vec4<f32>,
    // x: 1 / the haze's scale height; y: the height where its extinction is haze_per_m.
    haze: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// UNIFORM_BRANCHES: no shader branches or ends a loop on a condition made of uniforms alone
// (frame, species, terrain or canopy values and constants). lavapipe (Mesa 22.3) finds such
// conditions when it builds a pipeline and then, at every bind of that pipeline and every
// change of its uniform buffers, clones the shader, puts the uniforms' current values in,
// re-optimises it and fetches it from the shader cache, unless the result came out less than
// half smaller, in which case it stops trying. A reconstruction whose iteration count was
// such a uniform unrolled bigger, so it never stopped: measured on the demo's valley (frames
// 560-619), 1-8 mid-size trees made the forest pass 0.87 cu dearer with no pixel drawn at
// all. llvmpipe runs both sides of a branch anyway, so a select costs the same; a loop's bound
// joins a break that depends on the pixel, which lavapipe cannot evaluate in advance.

// A triangle over the whole picture on the far plane (reversed Z: depth 0), for the passes
// that shade every pixel left to them (the sky, the terrain's light); ndc is the pixel's
// clip-space position.
struct FullScreenOut {
    @builtin(position) position: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

fn full_screen_vertex(index: u32) -> FullScreenOut {
    // Vertices (-1,-1), (3,-1), (-1,3) cover the picture.
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    var out: FullScreenOut;
    out.ndc = uv * 2.0 - 1.0;
    out.position = vec4<f32>(out.ndc, 0.0, 1.0);
    return out;
}
@group(0) @binding(2) var shadow_map: texture_depth_2d_array;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

// The sun's visibility at camera-relative point `rel`: V of Fang et al. eq. 10, from the
// near cascade around the frame's centre, else the far one, dithered across the seam, with
// 4×4 texels of percentage-closer filtering; 1 outside both or without shadows.
fn sun_visibility(rel: vec3<f32>) -> f32 {
    return map_visibility(rel).x;
}

// The shadow maps at `rel`: x the sun's visibility (as `sun_visibility`), y whether they hold
// the shade between trees there (1 in the near cascade, 0 beyond it or without shadows).
fn map_visibility(rel: vec3<f32>) -> vec2<f32> {
    return cascade_visibility((frame.shadow_view_proj * vec4<f32>(rel, 1.0)).xyz, (frame.shadow_far_view_proj * vec4<f32>(rel, 1.0)).xyz);
}

// `map_visibility` at a point given by where it lies in the near and the far map (the maps
// are orthographic, so a vertex shader may find both and let them be interpolated).
fn cascade_visibility(p_near: vec3<f32>, p_far: vec3<f32>) -> vec2<f32> {
    return cascade_visibility_at(p_near, p_far, p_far);
}

// `cascade_visibility`, the far map read at `p_far_read` instead of `p_far` (which still
// decides between the cascades).
fn cascade_visibility_at(p_near: vec3<f32>, p_far: vec3<f32>, p_far_read: vec3<f32>) -> vec2<f32> {
    // Across the near cascade's edge each point takes one cascade or the other, the near one
    // with the probability of its share, by a noise fixed to the far map's texels (so it stays
    // put on the ground): one filtered lookup a pixel, where a blend would cost two.
    let near_share = select(0.0, region_share(p_near.xy, frame.shadow_near_region), frame.shadow_layers.x >= 0.0);
    let use_near = near_share > texel_noise(p_far.xy);
    let p = select(p_far_read, p_near, use_near);
    let layer = i32(select(frame.shadow_layers.y, frame.shadow_layers.x, use_near));
    // Past the far cascade's region, shadows fade out: there the lookup counts for nothing,
    // and one tap of it is enough (see `filtered_shadow`).
    let far_share = region_share(p_far.xy, frame.shadow_far_region);
    let taps = select(4u, 1u, !use_near && far_share <= 0.0);
    let lit = filtered_shadow(p, layer, select(frame.shadow.w, frame.shadow.y, use_near), taps);
    // The far map's texels (metres across, with a bias of three) hold the ground's and the
    // crowns' large shadows but not the neighbours' shade between trees: only the near
    // cascade counts as holding a point's shadows (y).
    let visibility = select(vec2<f32>(mix(1.0, lit, far_share), 0.0), vec2<f32>(lit, 1.0), use_near);
    // Without shadows this frame the lookup above read a map that holds none: it counts for
    // nothing (selects on the frame's flags, not branches: see UNIFORM_BRANCHES).
    return select(vec2<f32>(1.0, 0.0), visibility, frame.shadow.x >= 0.5);
}

// A stand seen from afar, by its crowns' optical depths along the view (tau_v) and towards
// the sun (tau_l), each a(θ) / cos θ · (h / s)² (h the trees' height, s their spacing): the
// crown points the eye sees lie at depths δ below the tops distributed as the view's gap
// fraction falls, p(δ) ∝ exp(-τ_v·δ/h) on [0, h], and the sun reaches depth δ through the
// neighbours with the gap fraction exp(-τ_l·δ/h) (the Boolean model; Nilson 1971, Bruneton &
// Neyret 2012, sec. 4). The two rays from one point are not independent: where they run
// closer than a crown's width they cross the same gaps, and a point the eye sees is one the
// sun's ray leaves through the opening the eye looks down (the crowns' hot spot; Kuusk 1985).
// At height z above the point they lie z·Δ apart (`stand_separation`, k = Δ·h / w, w the
// crowns' correlation length), and of the sun's depth the share they cross together,
// exp(-k·z/h) at each height, is taken off (at most the smaller depth, so the sun never sees
// a point better than the eye does): along δ, min(τ_v, τ_l)·(δ/h)·`shared_path`(k·δ/h).
// Averaged over the points the eye sees, the shared part evaluated at their mean depth δ̄
// (within 6.2 % of the integral over τ from 0.3 to 30 and k from 0 to 100): x, the sun's share,
// τ_v/(τ_v+τ_l') with τ_l' the sun's depth less the shared part, for a deep canopy, the whole
// crown's mean for a sparse one, and all of it where the rays coincide; y, δ̄ / h, for the
// neighbours' share of the sky.
fn stand_statistics(tau_v: f32, tau_l: f32, k: f32) -> vec2<f32> {
    let v = max(tau_v, 1e-4);
    let seen = 1.0 - exp(-v);
    let depth = max(1.0 / v - exp(-v) / seen, 0.0);
    let l = max(tau_l, 0.0);
    let apart = l - min(v, l) * shared_path(k * depth);
    let lit = v / (v + apart) * (1.0 - exp(-(v + apart))) / seen;
    return vec2<f32>(lit, depth);
}

// The mean over [0, x] of exp(-t): the share of a path of length x (in correlation lengths
// of separation at its far end) along which two diverging rays still cross the same gaps.
fn shared_path(x: f32) -> f32 {
    return select((1.0 - exp(-x)) / max(x, 1e-6), 1.0 - 0.5 * x, x < 1e-3);
}

// k of `stand_statistics`: how far apart the rays to the eye (`to_eye`) and to the sun (`l`)
// from a crown point run, per tree height climbed above ground of normal `n` (Δ = |v_xy·s_v
// - l_xy·s_l|, s the `slab_path`s: |v_xy / v_z - l_xy / l_z| on flat ground), in the crowns'
// correlation length w. Two discs of diameter D shifted by d overlap by about
// 1 - (4/π)·d/D, which exp(-d/w) follows for w = π·D/4; D = 2h·√(a(0°)/π) from the crowns'
// area from above, `area_top`, in tree heights squared: k = 2Δ / √(π·a(0°)).
fn stand_separation(to_eye: vec3<f32>, l: vec3<f32>, n: vec3<f32>, area_top: f32) -> f32 {
    let apart = length(to_eye.xy * slab_path(n, to_eye) - l.xy * slab_path(n, l));
    return 2.0 * apart * inverseSqrt(max(3.14159265 * area_top, 1e-6));
}

// The length of a ray along unit `dir` through a layer of crowns one tree height thick over
// ground of normal `n`, in tree heights: the trees stand vertical, so the layer's top lies a
// tree height above the ground straight up, and a ray climbs above the ground by n·dir / n.z
// per unit length (Proland's shear of the canonical crown layer onto the slope; on flat
// ground 1 / cos θ). The crowns' optical depth along `dir` is a(θ)·(h / s)² times this, a(θ)
// the crowns' area seen along it. The 0.05 as the flat optical depths clamp cos θ.
fn slab_path(n: vec3<f32>, dir: vec3<f32>) -> f32 {
    return n.z / max(dot(n, dir), 0.05);
}

// The ground's unit normal under a tree from its instance's packed x and y
// (src/render/forest/instances.rs `pack_normal_xy`); z is the rest, the ground facing up.
fn unpack_ground(packed: u32) -> vec3<f32> {
    let xy = unpack2x16snorm(packed);
    return vec3<f32>(xy, sqrt(max(1.0 - dot(xy, xy), 0.0)));
}

// The forest floor's share of the sun beyond the near cascade, under a stand of depths tau_v
// and tau_l: the gap fraction towards the sun from the floor, less the shared part of
// `stand_statistics` over the whole height.
fn stand_floor_lit(tau_v: f32, tau_l: f32, k: f32) -> f32 {
    let l = max(tau_l, 0.0);
    return exp(-(l - min(max(tau_v, 0.0), l) * shared_path(k)));
}

// How far a point `distance_m` from the eye is into the band where the scattered forest's
// trees fade out and the canopy layer fades in (`fade`: from, to; to = 0: no trees drawn, all
// canopy): 0 before it, 1 past it.
fn canopy_weight(distance_m: f32, fade: vec2<f32>) -> f32 {
    // A select, not a branch, on the uniform `fade` (see UNIFORM_BRANCHES above).
    return select(1.0, clamp((distance_m - fade.x) / max(fade.y - fade.x, 1e-3), 0.0, 1.0), fade.y > 0.0);
}


// Interleaved gradient noise (Jimenez 2014) on a grid of whole coordinates: a threshold in
// [0, 1) per cell that neighbours do not share.
fn grid_noise(cell: vec2<f32>) -> f32 {
    return fract(52.9829189 * fract(dot(cell, vec2<f32>(0.06711056, 0.00583715))));
}

// `grid_noise` on the far map's texel grid at clip point p.
fn texel_noise(p: vec2<f32>) -> f32 {
    return grid_noise(floor(p * (0.5 / frame.shadow.z)));
}

// How much a cascade serves clip-space point p of its map: 1 inside its region r (centre xy,
// half sides z < w), 0 outside, smooth between.
fn region_share(p: vec2<f32>, r: vec4<f32>) -> f32 {
    let edge = max(abs(p.x - r.x), abs(p.y - r.y));
    return 1.0 - smoothstep(r.z, r.w, edge);
}

// Percentage-closer filtering of map `layer` at clip-space point p of its texture (1 beyond
// its depth range), by `taps` (1 or 4) bilinear comparison taps. The window a map holds starts
// anywhere on its texture and wraps around the edges, which the sampler repeats across
// (src/render/shadow_job.rs): a caller samples only inside the window, within the cascade's
// region.
// The taps run in a loop because llvmpipe leaves a loop once no lane of a stamp wants another
// turn, whereas it runs both sides of every `if`: a stamp whose pixels all ask for one tap
// pays for one. (The first turn runs in any case.)
fn filtered_shadow(p: vec3<f32>, layer: i32, bias: f32, taps: u32) -> f32 {
    let uv = vec2<f32>(p.x * 0.5 + 0.5, 0.5 - p.y * 0.5);
    if (p.z > 1.0) {
        return 1.0;
    }
    // Four taps a texel off the centre on the diagonals: each filters 2×2 texels for about the
    // cost of one fetch, together a 4×4 footprint (measured against the geometry render,
    // softer than a tent and no costlier). One tap alone sits at the centre.
    let h = select(0.0, frame.shadow.z, taps > 1u);
    let depth = p.z - bias;
    var lit = 0.0;
    var k = 0u;
    loop {
        let offset = vec2<f32>(f32(k & 1u) * 2.0 - 1.0, f32(k >> 1u) * 2.0 - 1.0) * h;
        lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + offset, layer, depth);
        k += 1u;
        if (k >= taps) {
            break;
        }
    }
    return lit / f32(taps);
}

// Open land's albedo at the terrain's lowest altitude: the valleys' meadows (terrain.wgsl
// `terrain_albedo`) and the land beyond the heightmap (sky.wgsl `beyond_the_map`).
const MEADOW_ALBEDO: vec3<f32> = vec3<f32>(0.11, 0.15, 0.06);

// Display-linear tone mapping; the sRGB target encodes it. Same as lighting::tonemap.
fn tonemap(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(1.0) - exp(-x * frame.exposure);
}

// The sky's radiance at elevation sine `up` ≥ 0, without the sun: the sky pass draws it and
// water reflects it. Same as lighting::sky_radiance.
fn sky_radiance(up: f32) -> vec3<f32> {
    return mix(frame.sky_horizon.rgb, frame.sky_zenith.rgb, pow(up, 0.45));
}

// Haze along the view ray to camera-relative `rel`, towards the horizon colour. Same as
// lighting::apply_haze.
fn apply_haze(radiance: vec3<f32>, rel: vec3<f32>) -> vec3<f32> {
    let t = haze_transmittance(rel);
    return radiance * t + frame.sky_horizon.rgb * (1.0 - t);
}

// The haze's transmittance along the view ray to camera-relative `rel`: Koschmieder's
// extinction at the base height (frame.haze.y), falling as exp(-(z - base) / H) with height,
// integrated along the ray: its mean density is (e^-b - e^-a) / (a - b), a and b the ends'
// heights over the base in scale heights (no lower than 20 below it). Same as
// lighting::haze_transmittance.
fn haze_transmittance(rel: vec3<f32>) -> f32 {
    let eye = (frame.camera_z - frame.haze.y) * frame.haze.x;
    let a = max(eye, -20.0);
    let b = max(eye + rel.z * frame.haze.x, -20.0);
    let mean = select((exp(-b) - exp(-a)) / (a - b), exp(-0.5 * (a + b)), abs(a - b) < 1e-3);
    return exp(-length(rel) * frame.haze_per_m * mean);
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
    return lit_crown(albedo, occlusion, transmittance * hot_spot, ground_nz, depth_m, spacing_m, visibility);
}

// `forest_radiance` with the sun's transmittance through the crown times the hot spot given
// (`sun_factor`): the far forest finds both from statistics.
fn lit_crown(albedo: vec3<f32>, occlusion: f32, sun_factor: f32, ground_nz: f32, depth_m: f32, spacing_m: f32, visibility: f32) -> vec3<f32> {
    var neighbours = 1.0;
    if (spacing_m >= 0.0) {
        let d = max(depth_m, 0.0);
        neighbours = 1.0 / (1.0 + d * d / max(spacing_m * spacing_m, 1e-12));
    }
    let slope = 0.5 * (1.0 + clamp(ground_nz, -1.0, 1.0));
    let sun = frame.sun_irradiance.rgb * (sun_factor * visibility);
    let sky = frame.sky_irradiance.rgb * (occlusion * neighbours * slope);
    return albedo * (sun + sky) / 3.14159265;
}
