// Terrain: chunk templates instanced per chunk, heights read from a texture, drawn into the
// depth alone; then one full-screen pass lights every pixel the depth holds ground in, by the
// sun and the sky, hazed with distance. llvmpipe shades a 4×4 stamp once for each triangle that
// touches it, and distant triangles are thin: shaded while drawn, the ground ran its lighting
// about four times a pixel; deferred, once.

// Keep in sync with `TerrainUniforms` in src/render/terrain.rs.
struct TerrainParams {
    // Metres between samples (east, north).
    spacing: vec2<f32>,
    // Samples (east, north).
    grid_size: vec2<u32>,
    height_min: f32,
    // 1 / (max - min) of the scenario's height range; 0 for flat terrain.
    height_inv_range: f32,
    // The camera less the heightmap's south-west corner (east, north), metres: this frame's.
    camera_on_grid: vec2<f32>,
};

@group(1) @binding(0) var<uniform> terrain: TerrainParams;
@group(1) @binding(1) var heights: texture_2d<f32>;
@group(1) @binding(2) var normals: texture_2d<f32>;
@group(1) @binding(3) var normal_sampler: sampler;

// The far forest: 1 where the scatter puts trees on the terrain (src/render/canopy.rs).
override CANOPY: u32 = 0u;
// 1 where the terrain holds water (terrain.sea_level_m).
override WATER: u32 = 0u;

// Keep in sync with `CanopyUniforms` in src/render/canopy.rs: one lane per coverage channel.
struct Canopy {
    // The silhouette area of a tree of height 1 at view zenith cosine μ:
    // area[0] + area[1]·μ + area[2]·μ².
    area: array<vec4<f32>, 3>,
    // a(θ) / cos θ towards this frame's sun, and at 60° (the sky hemisphere's mean).
    sun_depth: vec4<f32>,
    sky_depth: vec4<f32>,
    // 1 / h² (0: no trees) and h, the root-mean-square tree height, metres.
    inv_height2: vec4<f32>,
    height: vec4<f32>,
    // The crowns as the eye sees them at each density node, log2(1 + τ_v) / 5 = k / 5:
    // 4k + 0, 1, 2 their linear albedo (r, g, b), 4k + 3 their sky visibility δ (Ao).
    crowns: array<vec4<f32>, 24>,
    // x, y: distances over which the impostors fade out and the canopy fades in.
    fade: vec4<f32>,
    // The density a texel value of 1 stands for: texels hold √(density / scale).
    density_scale: vec4<f32>,
    // k of the mip level log2(k · distance) the channel's billboards read.
    level_scale: vec4<f32>,
};

// Per coverage channel, Σ h² of the scattered trees per m² of ground, box-filtered and
// mipmapped over the heightmap's rectangle (src/forest/canopy.rs), stored as
// √(density / density_scale) in 8 bits.
@group(1) @binding(4) var canopy_density: texture_2d<f32>;
@group(1) @binding(5) var canopy_sampler: sampler;
@group(1) @binding(6) var<uniform> canopy: Canopy;
// The own crown's sunlit fraction per coverage channel, as the billboards' light fields give
// it this frame (src/render/crown_shade.rs): x by (1 − cos Δφ) / 2, Δφ the azimuth between the
// eye and the sun, y by view zenith cosine, and the layers by the mip level a billboard reads
// there (levels 2 to 5), each level's by log2(1 + τ_v) / 5, τ_v the stand's optical depth
// along the view; nodes at the texel centres.
@group(1) @binding(7) var canopy_crown_shade: texture_3d<f32>;
const CROWN_SHADE_NODES: vec2<f32> = vec2<f32>(10.0, 10.0);
const CROWN_SHADE_DENSITIES: f32 = 6.0;
const CROWN_SHADE_LEVELS: f32 = 4.0;

// The own crown's sunlit fraction of the channels, for the eye's direction `to_eye` (view
// zenith cosine `mu`) under the sun `l`, at `dist` metres in a stand of view optical depth
// `tau_v`, the channels mixed by `share`, at the level a billboard there reads, dithered
// between the two around it per pixel as the billboards' `whole_level` is (one fetch, not
// two: blending the two levels cost the terrain's shading 7 % more, 0.06 calibration units
// on the demo).
fn crown_sunlit(to_eye: vec3<f32>, l: vec3<f32>, mu: f32, dist: f32, tau_v: f32, share: vec4<f32>, pixel: vec2<f32>) -> f32 {
    let eye_h = to_eye.xy;
    let sun_h = l.xy;
    let cos_azimuth = clamp(dot(eye_h, sun_h) * inverseSqrt(max(dot(eye_h, eye_h) * dot(sun_h, sun_h), 1e-12)), -1.0, 1.0);
    let uv = (vec2<f32>(0.5 * (1.0 - cos_azimuth), mu) * (CROWN_SHADE_NODES - 1.0) + 0.5) / CROWN_SHADE_NODES;
    let level = clamp(log2(max(dot(share, canopy.level_scale) * dist, 1e-6)) - 2.0, 0.0, CROWN_SHADE_LEVELS - 1.0);
    let whole = min(floor(level + grid_noise(pixel - frame.pixel_origin.xy)), CROWN_SHADE_LEVELS - 1.0);
    let density = min(log2(1.0 + tau_v) / 5.0, 1.0) * (CROWN_SHADE_DENSITIES - 1.0) + 0.5;
    let layers = CROWN_SHADE_DENSITIES * CROWN_SHADE_LEVELS;
    return dot(share, textureSampleLevel(canopy_crown_shade, canopy_sampler, vec3<f32>(uv, (whole * CROWN_SHADE_DENSITIES + density) / layers), 0.0));
}

// The crowns the eye sees in a stand of view optical depth `tau_v`, the channels mixed by
// `share`: albedo (r, g, b) and sky visibility δ, linear in log2(1 + τ_v) between the
// density nodes as the crown shade's layers are. A dense stand shows its crowns' outer
// foliage (src/lightfield/crown_light.rs, `visible_crown`).
fn seen_crown(tau_v: f32, share: vec4<f32>) -> vec4<f32> {
    let x = min(log2(1.0 + tau_v) / 5.0, 1.0) * (CROWN_SHADE_DENSITIES - 1.0);
    let k = u32(min(floor(x), CROWN_SHADE_DENSITIES - 2.0));
    let a = 4u * k;
    let b = a + 4u;
    let below = vec4<f32>(dot(share, canopy.crowns[a]), dot(share, canopy.crowns[a + 1u]), dot(share, canopy.crowns[a + 2u]), dot(share, canopy.crowns[a + 3u]));
    let above = vec4<f32>(dot(share, canopy.crowns[b]), dot(share, canopy.crowns[b + 1u]), dot(share, canopy.crowns[b + 2u]), dot(share, canopy.crowns[b + 3u]));
    return mix(below, above, x - f32(k));
}

struct TerrainIn {
    // Template: cell offset within the chunk (x, y) and 1 for a skirt vertex (z).
    @location(0) cell: vec3<u32>,
    // Instance: the chunk's south-west corner relative to the camera, metres.
    @location(1) rel_origin: vec2<f32>,
    // Instance: the chunk's south-west cell in the grid.
    @location(2) cell_origin: vec2<u32>,
    // Instance: how far the chunk's skirts hang down, metres.
    @location(3) skirt_depth: f32,
};

// The template vertex `v` relative to the camera, metres.
fn template_point(v: TerrainIn) -> vec3<f32> {
    let cell = min(v.cell_origin + v.cell.xy, terrain.grid_size - vec2<u32>(1u));
    let local = vec2<f32>(cell - v.cell_origin) * terrain.spacing;
    let h = textureLoad(heights, vec2<i32>(cell), 0).r;
    let z = h - f32(v.cell.z) * v.skirt_depth;
    // Both terms are small: positions never leave the camera's neighbourhood in f32.
    return vec3<f32>(v.rel_origin + local, z - frame.camera_z);
}

// The depth of the camera's view, or of the sun's in the shadow passes: position only.
@vertex
fn vs_depth(v: TerrainIn) -> @builtin(position) vec4<f32> {
    return frame.view_proj * vec4<f32>(template_point(v), 1.0);
}

// The scene's depth, which the depth pass wrote (read-only in the shading pass).
@group(2) @binding(0) var scene_depth: texture_depth_2d;

// The full-screen triangle, whose depth test (Less) passes wherever the depth pass drew
// ground: the sky's pixels are skipped before shading.
@vertex
fn vs_shade(@builtin(vertex_index) index: u32) -> FullScreenOut {
    return full_screen_vertex(index);
}

// A point of the ground the camera sees.
struct Ground {
    // Relative to the camera, metres.
    rel_pos: vec3<f32>,
    // Where it lies on the heightmap's texels (0..1 east, north, texel centres at the samples).
    uv: vec2<f32>,
    // Metres above sea level.
    height: f32,
    // Where it lies on the heightmap's rectangle (0..1 east, north).
    canopy_uv: vec2<f32>,
    // Where it lies in the near and far shadow maps.
    shadow_near: vec3<f32>,
    shadow_far: vec3<f32>,
};

// The ground point at clip position `ndc` and depth `depth`, relative to the camera.
fn ground_at(ndc: vec2<f32>, depth: f32) -> Ground {
    let p = frame.inv_view_proj * vec4<f32>(ndc, depth, 1.0);
    let rel = p.xyz / p.w;
    // Continuous sample coordinates: sample (i, j) lies at (i, j).
    let grid = (rel.xy + terrain.camera_on_grid) / terrain.spacing;
    var g: Ground;
    g.rel_pos = rel;
    g.uv = (grid + 0.5) / vec2<f32>(terrain.grid_size);
    g.height = rel.z + frame.camera_z;
    g.canopy_uv = grid / vec2<f32>(max(terrain.grid_size - vec2<u32>(1u), vec2<u32>(1u)));
    g.shadow_near = (frame.shadow_view_proj * vec4<f32>(rel, 1.0)).xyz;
    g.shadow_far = (frame.shadow_far_view_proj * vec4<f32>(rel, 1.0)).xyz;
    return g;
}

const PI: f32 = 3.14159265;

// Keep in sync with lighting::terrain_albedo.
fn terrain_albedo(altitude: f32, slope_cos: f32) -> vec3<f32> {
    let forest = vec3<f32>(0.055, 0.085, 0.04);
    let high = vec3<f32>(0.16, 0.15, 0.11);
    let rock = vec3<f32>(0.20, 0.19, 0.17);
    let a = clamp(altitude, 0.0, 1.0);
    var by_altitude: vec3<f32>;
    if (a < 0.4) {
        by_altitude = mix(MEADOW_ALBEDO, forest, a / 0.4);
    } else {
        by_altitude = mix(forest, high, (a - 0.4) / 0.6);
    }
    let t = clamp((0.82 - slope_cos) / (0.82 - 0.64), 0.0, 1.0);
    return mix(by_altitude, rock, t * t * (3.0 - 2.0 * t));
}

// The forest on the ground at `in` (albedo `albedo`, normal n), and the shadow maps'
// visibility it read: L = (1 - k)·L_floor + k·L_crowns, with C = 1 - T_v the
// crowns' share of the view, w the canopy's weight across the trees' fade band (0 where
// the impostors stand, 1 beyond them) and k = w·C / (1 - (1 - w)·C) the crowns' share of what
// the impostors leave (k = w·C beyond the band).
// - The forest floor, wherever the scatter puts trees (under the impostors too): the shadow
//   maps where they hold it; beyond them, lit where the sun's ray misses the crowns (T_l),
//   less the gaps it shares with the eye's ray (`stand_floor_lit`); it sees the sky
//   through the gaps around it, over the whole hemisphere (`floor_sky_share`).
// - The crowns, lit by `forest_radiance` as the impostors are, with the albedo and δ of the
//   crown points the eye sees in their light fields (`seen_crown`), the neighbours' shade
//   and depth of `stand_statistics`, the far map's shade from outside the stand, and their
//   own crown's sunlit fraction: the mean of exp(-τ·path) over the crown the eye sees,
//   found in the light fields as the billboards find it (src/lightfield/crown_light.rs).
struct ForestOnGround {
    radiance: vec3<f32>,
    // The shadow maps' visibility it read (`map_visibility`).
    map: vec2<f32>,
};

fn forest_on_ground(in: Ground, n: vec3<f32>, albedo: vec3<f32>, pixel: vec2<f32>) -> ForestOnGround {
    let e = textureSample(canopy_density, canopy_sampler, in.canopy_uv);
    let d = e * e * canopy.density_scale;
    let dist = length(in.rel_pos);
    let to_eye = -in.rel_pos / max(dist, 1e-3);
    let w = canopy_weight(dist, canopy.fade.xy);
    let l = frame.sun_dir.xyz;
    // Optical depths of the crowns, the Boolean model's λ·a(θ) / cos θ per channel, summed:
    // the gap fraction along a direction is exp(-depth) (Bruneton & Neyret 2012, sec. 4;
    // Nilson 1971). On a slope the crown layer is sheared onto the ground, 1 / cos θ becoming
    // the ray's `slab_path` through it, as the impostors' `stand_lighting` takes it.
    let mu = clamp(to_eye.z, 0.0, 1.0);
    let seen = d * max(canopy.area[0] + mu * (canopy.area[1] + mu * canopy.area[2]), vec4<f32>(0.0));
    let seen_total = seen.x + seen.y + seen.z + seen.w;
    let tau_v = seen_total * slab_path(n, to_eye);
    // canopy.sun_depth holds a(θ_l) / cos θ_l (src/render/canopy.rs), for flat ground.
    let tau_l = dot(d, canopy.sun_depth) * max(l.z, 0.05) * slab_path(n, l);
    let t_v = exp(-tau_v);
    let v_dot_l = clamp(dot(to_eye, l), -1.0, 1.0);
    // The crowns the eye sees, the channels in proportion to their visible area.
    let share = seen / max(seen_total, 1e-12);
    let height = dot(share, canopy.height);
    // Beyond the near cascade the far map, which holds no scattered tree (the stand's shade
    // on its crowns and floor is `stand_statistics`'), is read where the sun's ray from the
    // ground leaves the stand's tops, a tree height above the ground under it (`slab_path`:
    // on a slope rising towards the sun the ray climbs above the ground slower than on flat
    // ground): it holds what shades the stand from outside (hills), and a grazing sun finds
    // there no acne of the ground's own depth.
    let tops = in.shadow_far + (frame.shadow_far_view_proj * vec4<f32>(l * (height * slab_path(n, l)), 0.0)).xyz;
    let map = cascade_visibility_at(in.shadow_near, in.shadow_far, tops);
    // The crowns' own hot spot, f(v, l) = 1 - a1·(1 - exp(-a2·γ)), as `forest_radiance`'s.
    let correlation = exp(-frame.tree_light.z * acos(v_dot_l));
    let area_top = dot(share, canopy.area[0] + canopy.area[1] + canopy.area[2]);
    let k = stand_separation(to_eye, l, n, area_top);
    let floor_lit = map.x * mix(stand_floor_lit(tau_v, tau_l, k), 1.0, map.y);
    let sun = frame.sun_irradiance.rgb * (max(dot(n, l), 0.0) * floor_lit);
    // The floor sees the sky through the gaps of the whole hemisphere (`floor_sky_share`),
    // the crowns' vertical depth λ·a taken from their area at 60° (canopy.sky_depth holds
    // a(60°) / cos 60°), times the sheared layer's n.z (`slab_path`).
    let sky = frame.sky_irradiance.rgb * (0.5 * (1.0 + n.z) * floor_sky_share(0.5 * dot(d, canopy.sky_depth) * n.z));
    let floor = albedo * (sun + sky) / PI;
    let crown = seen_crown(tau_v, share);
    let own = crown_sunlit(to_eye, l, mu, dist, tau_v, share, pixel);
    let hot_spot = 1.0 - frame.tree_light.y * (1.0 - correlation);
    let spacing = inverseSqrt(max(dot(d, canopy.inv_height2), 1e-8));
    let stats = stand_statistics(tau_v, tau_l, k);
    // The near cascade holds the ground's own shade under the crowns, not theirs.
    let crowns = lit_crown(crown.rgb, crown.a, own * hot_spot, n.z, stats.y * height, spacing, stats.x * mix(map.x, 1.0, map.y));
    // The ground is seen only where no impostor stands: in the band, the impostors still cover
    // (1 - w)·C of the view (their dithered fade keeps a share 1 - w of each tree), so the
    // crowns' share of the rest is w·C / (1 - (1 - w)·C). With w·C alone, pixels a faded tree
    // left showed the floor where its neighbours' crowns would be, and a dense stand's mean
    // dipped by up to 15 % across the band.
    let c = 1.0 - t_v;
    return ForestOnGround(mix(floor, crowns, w * c / max(1.0 - (1.0 - w) * c, 1e-4)), map);
}

// The share of the sky a forest floor sees through a Boolean stand of crowns of vertical
// optical depth x (λ·a): the cosine-weighted mean over the hemisphere of the gap fraction
// exp(-x / cos θ), 2·E3(x) (E3 the exponential integral; Nilson 1971). As the rational
// exp(-x)·(1 + p·x) / (1 + (p + 1)·x + (p / 2)·x²), p = 1.57: exact at x = 0 with its slope
// there (-2) and along its tail (2·exp(-x) / x), within 1.6 % of it for x from 0 to 6
// (`lighting::floor_sky_share`, which it mirrors). The gap fraction at 60° alone, exp(-2x),
// read 10 % under it where the floor sees half the sky and 30 % under where it sees a fifth.
fn floor_sky_share(x: f32) -> f32 {
    return exp(-x) * (1.0 + 1.57 * x) / (1.0 + 2.57 * x + 0.785 * x * x);
}

// Water (terrain.sea_level_m), flat: a Fresnel mirror of the sky, the sun's glitter on a
// wind-roughened surface, and the dark water body lit by the sun and the sky. Keep in sync
// with lighting::shade_water.
const WATER_ALBEDO: vec3<f32> = vec3<f32>(0.010, 0.022, 0.030);
// Cox & Munk's (1954) mean square slope of the sea for a 3 m/s wind: 0.003 + 0.00512·3.
const WATER_SLOPE_VARIANCE: f32 = 0.01836;

// Schlick's approximation of water's Fresnel reflectance (0.02 at normal incidence).
fn water_fresnel(cos_theta: f32) -> f32 {
    let m = 1.0 - clamp(cos_theta, 0.0, 1.0);
    return 0.02 + 0.98 * m * m * m * m * m;
}

// Radiance leaving water towards the eye (unit `to_eye`), with the sun's visibility
// `sun_visible`. The glitter is Cox & Munk's: E·F·p(slope) / (4·cos θv·cos⁴ β), with p the
// Gaussian of the facet slopes that mirror the sun into the eye.
fn shade_water(to_eye: vec3<f32>, sun_visible: f32) -> vec3<f32> {
    let l = frame.sun_dir.xyz;
    let mu_v = max(to_eye.z, 1e-3);
    let reflected = water_fresnel(mu_v) * sky_radiance(mu_v);
    let h = normalize(to_eye + l);
    let cos_b = max(h.z, 1e-3);
    let cos2 = cos_b * cos_b;
    let slopes = exp(-(1.0 - cos2) / (cos2 * WATER_SLOPE_VARIANCE)) / (PI * WATER_SLOPE_VARIANCE * cos2 * cos2);
    let glitter = frame.sun_irradiance.rgb * (water_fresnel(dot(to_eye, h)) * slopes * sun_visible / (4.0 * mu_v));
    let body = WATER_ALBEDO * (1.0 - water_fresnel(mu_v)) * (frame.sun_irradiance.rgb * (max(l.z, 0.0) * sun_visible) + frame.sky_irradiance.rgb) / PI;
    return reflected + glitter + body;
}

@fragment
fn fs_shade(pixel: FullScreenOut) -> @location(0) vec4<f32> {
    let in = ground_at(pixel.ndc, textureLoad(scene_depth, vec2<i32>(pixel.position.xy), 0));
    // w: the samples' water flags, filtered: the shore lies where they reach one half.
    let normal_water = textureSample(normals, normal_sampler, in.uv);
    let n = normalize(normal_water.xyz);
    let altitude = (in.height - terrain.height_min) * terrain.height_inv_range;
    let albedo = terrain_albedo(altitude, n.z);
    // Lambert sun plus the part of the sky a tilted surface sees: lighting::shade_terrain.
    var visibility: vec2<f32>;
    var radiance: vec3<f32>;
    if (CANOPY == 1u) {
        let forest = forest_on_ground(in, n, albedo, pixel.position.xy);
        radiance = forest.radiance;
        visibility = forest.map;
    } else {
        visibility = cascade_visibility(in.shadow_near, in.shadow_far);
        let sun = frame.sun_irradiance.rgb * (max(dot(n, frame.sun_dir.xyz), 0.0) * visibility.x);
        let sky = frame.sky_irradiance.rgb * (0.5 * (1.0 + n.z));
        radiance = albedo * (sun + sky) / PI;
    }
    let distance = length(in.rel_pos);
    if (WATER == 1u) {
        let water = smoothstep(0.4, 0.6, normal_water.w);
        radiance = mix(radiance, shade_water(-in.rel_pos / max(distance, 1e-3), visibility.x), water);
    }
    return vec4<f32>(tonemap(apply_haze(radiance, in.rel_pos)), 1.0);
}
