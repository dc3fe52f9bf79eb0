// Terrain: chunk templates instanced per chunk, heights read from a texture, lit by the sun
// and the sky, hazed with distance.

// Keep in sync with `TerrainUniforms` in src/render/terrain.rs.
struct TerrainParams {
    // Metres between samples (east, north).
    spacing: vec2<f32>,
    // Samples (east, north).
    grid_size: vec2<u32>,
    height_min: f32,
    // 1 / (max - min) of the scenario's height range; 0 for flat terrain.
    height_inv_range: f32,
    _pad: vec2<f32>,
};

@group(1) @binding(0) var<uniform> terrain: TerrainParams;
@group(1) @binding(1) var heights: texture_2d<f32>;
@group(1) @binding(2) var normals: texture_2d<f32>;
@group(1) @binding(3) var normal_sampler: sampler;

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

struct TerrainOut {
    @builtin(position) position: vec4<f32>,
    @location(0) rel_pos: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) height: f32,
};

@vertex
fn vs_main(v: TerrainIn) -> TerrainOut {
    let cell = min(v.cell_origin + v.cell.xy, terrain.grid_size - vec2<u32>(1u));
    let local = vec2<f32>(cell - v.cell_origin) * terrain.spacing;
    let h = textureLoad(heights, vec2<i32>(cell), 0).r;
    let z = h - f32(v.cell.z) * v.skirt_depth;
    // Both terms are small: positions never leave the camera's neighbourhood in f32.
    let rel = vec3<f32>(v.rel_origin + local, z - frame.camera_z);
    var out: TerrainOut;
    out.position = frame.view_proj * vec4<f32>(rel, 1.0);
    out.rel_pos = rel;
    out.uv = (vec2<f32>(cell) + 0.5) / vec2<f32>(terrain.grid_size);
    out.height = h;
    return out;
}

const PI: f32 = 3.14159265;

// Keep in sync with lighting::terrain_albedo.
fn terrain_albedo(altitude: f32, slope_cos: f32) -> vec3<f32> {
    let meadow = vec3<f32>(0.11, 0.15, 0.06);
    let forest = vec3<f32>(0.055, 0.085, 0.04);
    let high = vec3<f32>(0.16, 0.15, 0.11);
    let rock = vec3<f32>(0.20, 0.19, 0.17);
    let a = clamp(altitude, 0.0, 1.0);
    var by_altitude: vec3<f32>;
    if (a < 0.4) {
        by_altitude = mix(meadow, forest, a / 0.4);
    } else {
        by_altitude = mix(forest, high, (a - 0.4) / 0.6);
    }
    let t = clamp((0.82 - slope_cos) / (0.82 - 0.64), 0.0, 1.0);
    return mix(by_altitude, rock, t * t * (3.0 - 2.0 * t));
}

@fragment
fn fs_main(in: TerrainOut) -> @location(0) vec4<f32> {
    let n = normalize(textureSample(normals, normal_sampler, in.uv).xyz);
    let altitude = (in.height - terrain.height_min) * terrain.height_inv_range;
    let albedo = terrain_albedo(altitude, n.z);
    // Lambert sun plus the part of the sky a tilted surface sees: lighting::shade_terrain.
    let sun = frame.sun_irradiance.rgb * (max(dot(n, frame.sun_dir.xyz), 0.0) * sun_visibility(in.rel_pos));
    let sky = frame.sky_irradiance.rgb * (0.5 * (1.0 + n.z));
    let radiance = albedo * (sun + sky) / PI;
    return vec4<f32>(tonemap(apply_haze(radiance, length(in.rel_pos))), 1.0);
}
