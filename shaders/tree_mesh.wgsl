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
    // Scene only: x camera-relative height of the tree's top, y spacing, z mip level.
    @location(7) @interpolate(flat) tree: vec3<f32>,
    // Scene only: the tree's height, metres.
    @location(8) @interpolate(flat) height: f32,
    // Scene only: the ground's normal under the tree.
    @location(9) @interpolate(flat) ground: vec3<f32>,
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
    out.tree = vec3<f32>(0.0);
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
    @location(8) spacing: f32,
    @location(9) ground: u32,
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
    out.ground = unpack_ground(inst.ground);
    out.tree = vec3<f32>(inst.base.z + inst.height, inst.spacing, mip_level(centre, species.sphere.w * inst.height));
    out.position = frame.view_proj * vec4<f32>(rel, 1.0);
    out.uv = v.uv;
    out.albedo = v.albedo;
    out.textured = v.textured;
    out.occlusion = v.occlusion;
    out.rel_pos = rel;
    return out;
}

// Where a mesh finds the sun's path through its own crown: false, in the light field's views
// nearest the sun, as the impostors do (so that the report compares reconstruction alone);
// true, in the shadow map the meshes cast into, for a scene drawn as geometry with no light
// field baked (`--trees geometry`). Set per pipeline (src/render/forest/pipelines.rs).
override PATH_FROM_MAP: bool = false;

// The sun's path through its own crown to camera-relative point `rel` of a tree whose bounding
// sphere lies `to_centre` away with `radius` (metres): how far the point lies behind the first
// surface the sun meets on its way there, in the shadow map the meshes cast into (the near
// cascade where it holds the point, else the far one), read between the four texels around
// it (the nearest of the four leaves a tilted surface a texel's depth behind itself: grove
// frame 240 at 640×360 measured 36.8 dB against the light field's path, the interpolated
// depth 41.6 dB; a bias of a quarter to two texels more only lowered it). At most the sphere's chord
// from where the sun's ray enters it: a surface before that is a neighbour's, whose shade
// V(P_l) counts apart. The light field's `light_path` finds the same from its views' depths.
fn mapped_light_path(rel: vec3<f32>, to_centre: vec3<f32>, radius: f32) -> f32 {
    let l = frame.sun_dir.xyz;
    let o = -to_centre;
    let b = dot(o, l);
    let chord = max(-b + sqrt(max(b * b - dot(o, o) + radius * radius, 0.0)), 0.0);
    let p_near = (frame.shadow_view_proj * vec4<f32>(rel, 1.0)).xyz;
    let p_far = (frame.shadow_far_view_proj * vec4<f32>(rel, 1.0)).xyz;
    // `&`, not `&&`: a short circuit on the uniform half is a branch (see UNIFORM_BRANCHES).
    let use_near = (frame.shadow_layers.x >= 0.0) & (region_share(p_near.xy, frame.shadow_near_region) >= 1.0);
    let p = select(p_far, p_near, use_near);
    let layer = i32(select(frame.shadow_layers.y, frame.shadow_layers.x, use_near));
    // The maps are orthographic: their depth changes at one rate per metre towards the sun.
    let near = frame.shadow_view_proj;
    let far = frame.shadow_far_view_proj;
    let rate = -select(dot(vec3<f32>(far[0][2], far[1][2], far[2][2]), l), dot(vec3<f32>(near[0][2], near[1][2], near[2][2]), l), use_near);
    // The window a map holds wraps around its texture's edges (see `filtered_shadow`); the
    // first surface is read between the four texels around the point.
    let size = i32(textureDimensions(shadow_map).x);
    let texel = vec2<f32>(p.x * 0.5 + 0.5, 0.5 - p.y * 0.5) * f32(size) - 0.5;
    let base = vec2<i32>(floor(texel));
    let f = texel - floor(texel);
    var depths: array<f32, 4>;
    for (var k = 0; k < 4; k++) {
        let c = ((base + vec2<i32>(k & 1, k >> 1u)) % size + size) % size;
        depths[k] = textureLoad(shadow_map, c, layer, 0);
    }
    let first = mix(mix(depths[0], depths[1], f.x), mix(depths[2], depths[3], f.x), f.y);
    let behind = (p.z - first) / max(rate, 1e-12);
    return select(0.0, clamp(behind, 0.0, chord), (frame.shadow.x >= 0.5) & (p.z <= 1.0));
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
    // The sun's path through the crown, in tree heights: from the light field's views, lit
    // as the impostors are, or from the shadow map where no light field was baked.
    var path: f32;
    if (PATH_FROM_MAP) {
        let radius = species.sphere.w * in.height;
        let to_centre = -rotate_yaw(in.local * radius, in.yaw);
        path = mapped_light_path(in.rel_pos, to_centre, radius) / in.height;
    } else {
        path = light_path(in.local, sun_view_weights(in.yaw), in.tree.z) * species.sphere.w;
    }
    let v_dot_l = dot(-normalize(in.rel_pos), frame.sun_dir.xyz);
    // V(P_l): the sun's visibility where its ray enters the crown, a little outside it.
    let entry = in.rel_pos + frame.sun_dir.xyz * ((path + 0.05 * species.sphere.w) * in.height);
    let lit = stand_lighting(in.tree.x - in.rel_pos.z, in.tree.y, in.height, entry, -normalize(in.rel_pos), in.ground);
    let radiance = forest_radiance(albedo, in.occlusion, path, v_dot_l, in.ground.z, lit.y, in.tree.y, lit.x);
    return vec4<f32>(tonemap(apply_haze(radiance, in.rel_pos)), 1.0);
}

// The sun's shadow map: the mesh seen from the sun, depth only; leaf cards keep their cut-out.
@fragment
fn fs_shadow_mesh(in: ModelOut) {
    var albedo: vec3<f32>;
    if (!model_albedo(in, &albedo)) {
        discard;
    }
}
