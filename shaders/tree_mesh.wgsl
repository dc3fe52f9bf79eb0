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
// Group 0 holds only this in the bake (binding 0 is the scene's frame, unused there).
@group(0) @binding(1) var<uniform> bake_view: BakeView;

struct ModelOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) albedo: vec3<f32>,
    @location(2) textured: f32,
    @location(3) occlusion: f32,
    // Scene only: camera-relative position, for haze.
    @location(4) rel_pos: vec3<f32>,
    // Scene only: position in the light field's frame (bounding sphere = unit sphere).
    @location(5) local: vec3<f32>,
    @location(6) @interpolate(flat) yaw: vec2<f32>,
    // Scene only: x camera-relative height of the tree's top, y spacing, z ground n.z, w mip.
    @location(7) @interpolate(flat) tree: vec4<f32>,
    // Scene only: the tree's height, metres.
    @location(8) @interpolate(flat) height: f32,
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
    out.local = p;
    out.yaw = vec2<f32>(1.0, 0.0);
    out.tree = vec4<f32>(0.0);
    out.height = 1.0;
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
    @location(8) stand: vec2<f32>,
};

@vertex
fn vs_scene(v: ModelIn, inst: TreeInstanceIn) -> ModelOut {
    // Clockwise yaw: model north turns to the yaw heading (as in impostor.wgsl).
    let rel = inst.base + rotate_yaw(v.position * inst.height, inst.yaw);
    let centre = inst.base + rotate_yaw(species.sphere.xyz * inst.height, inst.yaw);
    var out: ModelOut;
    out.local = (v.position - species.sphere.xyz) / species.sphere.w;
    out.yaw = inst.yaw;
    out.height = inst.height;
    out.tree = vec4<f32>(inst.base.z + inst.height, inst.stand, mip_level(centre, species.sphere.w * inst.height));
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
    if (faded_out(in.position.xy, length(in.rel_pos))) {
        discard;
    }
    var albedo: vec3<f32>;
    if (!model_albedo(in, &albedo)) {
        discard;
    }
    // Lit as the impostors are: the sun's path through the crown from the light field's views.
    let path = light_path(in.local, sun_view_weights(in.yaw), in.tree.w) * species.sphere.w;
    let v_dot_l = dot(-normalize(in.rel_pos), frame.sun_dir.xyz);
    // V(P_l): the sun's visibility where its ray enters the crown, a little outside it.
    let entry = in.rel_pos + frame.sun_dir.xyz * ((path + 0.05 * species.sphere.w) * in.height);
    let lit = stand_lighting(in.tree.x - in.rel_pos.z, in.tree.y, in.height, entry, -normalize(in.rel_pos));
    let radiance = forest_radiance(albedo, in.occlusion, path, v_dot_l, in.tree.z, lit.y, in.tree.y, lit.x);
    return vec4<f32>(tonemap(apply_haze(radiance, length(in.rel_pos))), 1.0);
}

// The sun's shadow map: the mesh seen from the sun, depth only; leaf cards keep their cut-out.
@fragment
fn fs_shadow_mesh(in: ModelOut) {
    var albedo: vec3<f32>;
    if (!model_albedo(in, &albedo)) {
        discard;
    }
}
