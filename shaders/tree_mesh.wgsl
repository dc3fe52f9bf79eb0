// Tree meshes: drawn into the light field's views when baking (vs_bake/fs_bake), and into
// the scene as the ground truth (vs_scene/fs_scene). Both shade alike: see tree_shading.

// Keep in sync with `TreeVertex` in src/forest/model.rs.
struct ModelIn {
    @location(0) position: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) albedo: vec3<f32>,
    @location(3) textured: f32,
    @location(4) occlusion: f32,
};

@group(1) @binding(0) var model_texture: texture_2d<f32>;
@group(1) @binding(1) var model_sampler: sampler;

// Keep in sync with `BakeView` in src/lightfield/bake.rs.
struct BakeView {
    right: vec4<f32>,
    up: vec4<f32>,
    back: vec4<f32>,
    // xyz: bounding sphere centre (model units), w: its radius.
    sphere: vec4<f32>,
};
@group(2) @binding(0) var<uniform> bake_view: BakeView;

struct ModelOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) albedo: vec3<f32>,
    @location(2) textured: f32,
    @location(3) occlusion: f32,
    // Scene only: camera-relative position, for haze.
    @location(4) rel_pos: vec3<f32>,
};

// Albedo of a model fragment; false where the leaf texture cuts it out.
fn model_albedo(in: ModelOut, albedo: ptr<function, vec3<f32>>) -> bool {
    var colour = in.albedo;
    if (in.textured > 0.5) {
        let t = textureSample(model_texture, model_sampler, in.uv);
        if (t.a < 0.5) {
            return false;
        }
        colour *= t.rgb;
    }
    *albedo = colour;
    return true;
}

@vertex
fn vs_bake(v: ModelIn) -> ModelOut {
    // Orthographic view of the bounding sphere: x, y in [-1, 1], depth 0 at the camera side.
    let p = (v.position - bake_view.sphere.xyz) / bake_view.sphere.w;
    var out: ModelOut;
    out.position = vec4<f32>(dot(p, bake_view.right.xyz), dot(p, bake_view.up.xyz), 0.5 - 0.5 * dot(p, bake_view.back.xyz), 1.0);
    out.uv = v.uv;
    out.albedo = v.albedo;
    out.textured = v.textured;
    out.occlusion = v.occlusion;
    out.rel_pos = vec3<f32>(0.0);
    return out;
}

struct BakeTargets {
    // Albedo (sRGB target) and coverage.
    @location(0) colour: vec4<f32>,
    // x: depth along the view axis in [0, 1] (0 nearest the camera); y: self-occlusion.
    @location(1) data: vec2<f32>,
};

@fragment
fn fs_bake(in: ModelOut) -> BakeTargets {
    var albedo: vec3<f32>;
    if (!model_albedo(in, &albedo)) {
        discard;
    }
    var out: BakeTargets;
    out.colour = vec4<f32>(albedo, 1.0);
    out.data = vec2<f32>(in.position.z, in.occlusion);
    return out;
}

// Keep in sync with `TreeInstance` in src/render/forest.rs.
struct TreeInstanceIn {
    @location(5) base: vec3<f32>,
    @location(6) height: f32,
    @location(7) yaw: vec2<f32>,
};

@vertex
fn vs_scene(v: ModelIn, inst: TreeInstanceIn) -> ModelOut {
    // Clockwise yaw: model north turns to the yaw heading (as in impostor.wgsl).
    let p = v.position * inst.height;
    let rel = inst.base + vec3<f32>(inst.yaw.x * p.x + inst.yaw.y * p.y, -inst.yaw.y * p.x + inst.yaw.x * p.y, p.z);
    var out: ModelOut;
    out.position = frame.view_proj * vec4<f32>(rel, 1.0);
    out.uv = v.uv;
    out.albedo = v.albedo;
    out.textured = v.textured;
    out.occlusion = v.occlusion;
    out.rel_pos = rel;
    return out;
}

@fragment
fn fs_scene(in: ModelOut) -> @location(0) vec4<f32> {
    var albedo: vec3<f32>;
    if (!model_albedo(in, &albedo)) {
        discard;
    }
    return vec4<f32>(tonemap(apply_haze(tree_radiance(albedo, in.occlusion), length(in.rel_pos))), 1.0);
}
