// Distant billboards on silhouette cards: the corners of a card in the plane of the baked view
// nearest the eye (or, for a shadow caster, the sun), its depth pre-pass, its colour pass and
// its shadow caster. Composed after impostor.wgsl into the impostor pipelines' source, whose
// instance input, view weights, crossfade and lighting it uses.

// A corner of a silhouette card: in clip space, camera-relative, and its point in the view's
// image (0..1; the card lies in the view's plane, where the image coordinates are affine, so
// interpolation gives them exactly); and the tree's mip level.
struct CardCorner {
    clip: vec4<f32>,
    rel: vec3<f32>,
    uv: vec2<f32>,
    lod: f32,
};

// Corner k of 4 of the card that holds the silhouette of view `v` of the instance with bounding
// sphere `sphere`, in that view's plane through the sphere's centre: the plane the billboard
// mode samples, so every ray through the card meets the view where the fragment shader reads
// it. The card spans the extents of the tree's mip level and the next: a card reads one of the
// two (`whole_level`). Every card pipeline places its corners here, so that a card's depth pass
// and colour pass (both `@invariant`) rasterise it to the same depths, bit for bit.
fn card_corner(k: u32, inst: InstanceIn, sphere: vec4<f32>, v: u32) -> CardCorner {
    let lod = mip_level(sphere.xyz, sphere.w);
    let f = lf_views[v];
    let levels = countTrailingZeros(species.counts.w) + 1u;
    let fine = min(u32(lod), levels - 1u);
    let a = lf_extents[v * levels + fine];
    let b = lf_extents[v * levels + min(fine + 1u, levels - 1u)];
    let lo = min(a.xz, b.xz);
    // Both empty: a card of no area (lo > hi would span the square reversed).
    let hi = max(max(a.yw, b.yw), lo);
    var corners = array<vec2<f32>, 4>(vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));
    let c = mix(lo, hi, corners[k % 4u]);
    let local = c.x * f.right.xyz + c.y * f.up.xyz;
    var out: CardCorner;
    out.rel = sphere.xyz + rotate_yaw(local * sphere.w, inst.yaw);
    out.clip = frame.view_proj * vec4<f32>(out.rel, 1.0);
    out.uv = vec2<f32>(c.x * 0.5 + 0.5, 0.5 - c.y * 0.5);
    out.lod = lod;
    return out;
}

// The baked view nearest the direction from the instance to the eye: the one its billboard
// shows.
fn eye_card_view(inst: InstanceIn, sphere: vec4<f32>) -> u32 {
    let eye = eye_view_weights(inst, sphere);
    return eye.views[nearest_view(eye)];
}

// A billboard's shadow caster: the silhouette card of the view nearest the sun, drawn
// orthographically along the sun, with as few vertex outputs as `CardDepthOut`.
struct ShadowCardOut {
    @builtin(position) position: vec4<f32>,
    @location(0) card_uv: vec2<f32>,
    @location(1) @interpolate(flat) view: u32,
    @location(2) @interpolate(flat) lod: f32,
};

@vertex
fn vs_shadow_card(@builtin(vertex_index) k: u32, inst: InstanceIn) -> ShadowCardOut {
    let sphere = instance_sphere(inst);
    let sun = sun_view_weights(inst.yaw);
    let view = sun.views[nearest_view(sun)];
    let c = card_corner(k, inst, sphere, view);
    var out: ShadowCardOut;
    out.position = c.clip;
    out.card_uv = c.uv;
    out.view = view;
    out.lod = c.lod;
    return out;
}

// A distant billboard on its silhouette card is drawn twice. First its depth alone: the card's
// own depth stands (it lies in the billboard's plane), so with no frag_depth written the depth
// test runs before the shader and trees hidden behind nearer ones or the ground cost nothing,
// and this shader only decides coverage (one fetch). Then its colour, with the depth test
// `Equal` and no discard: llvmpipe then tests depth before the shader and skips every 4 × 4
// stamp of the card that a nearer tree or the ground hides, so the lighting runs about once
// per pixel shown instead of once per card pixel that was nearest when it was drawn.
// The depth pass carries only what coverage needs: llvmpipe sets up and interpolates every
// output of the vertex shader for each of a card's triangles and stamps.
struct CardDepthOut {
    // Invariant, and placed by `card_corner` as the colour pass's: both must rasterise the
    // card to the same depths, bit for bit.
    @builtin(position) @invariant position: vec4<f32>,
    @location(0) card_uv: vec2<f32>,
    @location(1) @interpolate(flat) view: u32,
    // x: the tree's mip level, y: its distance from the eye, z: its bounding radius (metres).
    @location(2) @interpolate(flat) tree: vec3<f32>,
};

@vertex
fn vs_card_depth(@builtin(vertex_index) k: u32, inst: InstanceIn) -> CardDepthOut {
    let sphere = instance_sphere(inst);
    let view = eye_card_view(inst, sphere);
    let c = card_corner(k, inst, sphere, view);
    var out: CardDepthOut;
    out.position = c.clip;
    out.card_uv = c.uv;
    out.view = view;
    out.tree = vec3<f32>(c.lod, length(sphere.xyz), sphere.w);
    return out;
}

// Where the view nearest the eye covers the card (the card lies in its plane, so the card's
// own image point is where the billboard reads it), at the whole level `whole_level` picks.
@fragment
fn fs_card_depth(in: CardDepthOut) {
    if (crossfade_discards_at(in.position.xy, in.tree.y, in.tree.z) || faded_out(in.position.xy, in.tree.y)) {
        discard;
    }
    let level = whole_level(in.tree.x, in.card_uv);
    if (textureSampleLevel(lf_colour, lf_sampler, in.card_uv, i32(in.view), level).a < alpha_cut(in.tree.x)) {
        discard;
    }
}

// The colour pass after `fs_card_depth`, whose vertex outputs are as few for the same reason.
struct CardOut {
    // As `CardDepthOut::position`.
    @builtin(position) @invariant position: vec4<f32>,
    // The card's point, camera-relative: the point of the billboard's plane the ray meets.
    @location(0) rel_pos: vec3<f32>,
    @location(1) card_uv: vec2<f32>,
    // The view nearest the eye (the card's) and the one nearest the sun.
    @location(2) @interpolate(flat) views: vec2<u32>,
    // The bounding sphere: camera-relative centre, radius (metres).
    @location(3) @interpolate(flat) sphere: vec4<f32>,
    @location(4) @interpolate(flat) yaw: vec2<f32>,
    @location(5) @interpolate(flat) lod: f32,
    // As `ProxyOut::tree`.
    @location(6) @interpolate(flat) tree: vec3<f32>,
};

@vertex
fn vs_card(@builtin(vertex_index) k: u32, inst: InstanceIn) -> CardOut {
    let sphere = instance_sphere(inst);
    let sun = sun_view_weights(inst.yaw);
    let view = eye_card_view(inst, sphere);
    let c = card_corner(k, inst, sphere, view);
    var out: CardOut;
    out.position = c.clip;
    out.rel_pos = c.rel;
    out.card_uv = c.uv;
    out.views = vec2<u32>(view, sun.views[nearest_view(sun)]);
    out.sphere = sphere;
    out.yaw = inst.yaw;
    out.lod = c.lod;
    out.tree = vec3<f32>(inst.base.z + inst.height, inst.stand);
    return out;
}

// Only pixels the depth pass kept pass the equal test: no discard. The billboard's colour and
// occlusion where the card's view holds them, lit as `shade` lights a billboard.
@fragment
fn fs_card(in: CardOut) -> @location(0) vec4<f32> {
    let lod = whole_level(in.lod, in.card_uv);
    let colour = textureSampleLevel(lf_colour, lf_sampler, in.card_uv, i32(in.views.x), lod);
    let occlusion = textureSampleLevel(lf_data, lf_sampler, in.card_uv, i32(in.views.x), lod).y;
    let albedo = colour.rgb / max(colour.a, 1e-4);
    let local = unrotate_yaw(in.rel_pos - in.sphere.xyz, in.yaw) / in.sphere.w;
    let path = view_light_path(local, in.views.y, lod).x * species.sphere.w;
    return light_point(albedo, clamp(occlusion, 0.0, 1.0), in.rel_pos, path, in.sphere.w, in.tree);
}

// A billboard's shadow: where the view nearest the sun covers its silhouette card, which lies
// in that view's plane. Billboards have no depth, so the card's own stands, and with no
// frag_depth written the depth test runs before the shader.
@fragment
fn fs_shadow_card(in: ShadowCardOut) {
    // The nearest whole level: one level read, not two (see `whole_level`).
    let coverage = textureSampleLevel(lf_colour, lf_sampler, in.card_uv, i32(in.view), round(in.lod)).a;
    if (coverage < alpha_cut(in.lod)) {
        discard;
    }
}
