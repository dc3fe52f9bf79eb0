// Distant billboards on silhouette cards: the corners of a card in the plane of the baked view
// nearest the eye (or, for a shadow caster, the sun), its coverage pass, its deferred light
// and its shadow caster. Composed after impostor.wgsl into the impostor pipelines' source, whose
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
// it. The card (`tapered_card_corner`) holds what the tree's mip level and the next can read as
// tree: a card reads one of the two (`whole_level`). Every card pipeline places its corners here.
fn card_corner(k: u32, inst: InstanceIn, sphere: vec4<f32>, v: u32) -> CardCorner {
    let lod = mip_level(sphere.xyz, sphere.w);
    let f = lf_views[v];
    let c = tapered_card_corner(v, lod, k);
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

// A distant billboard is drawn once, on its silhouette card, and lit deferred. The card's
// own depth stands (it lies in the billboard's plane), so with no frag_depth written the depth
// test runs before the shader and trees hidden behind nearer ones or the ground cost nothing;
// its shader only decides coverage (one fetch) and writes, where the tree is, which tree and
// view it is (`CardId`) and the species' stencil mark. Then one full-screen triangle per species
// (`fs_card_light`), its stencil test `Equal`, lights every pixel that species' cards kept:
// llvmpipe skips each 4 × 4 stamp its stencil test fails whole, so the lighting (the sun's
// path, the shadow lookup, haze) runs once per pixel shown. Before, a second draw of every card
// lit it, depth test `Equal`: that set up and rasterised every card a second time, and lit a
// stamp once for each card with a pixel shown in it.
// The coverage pass carries only what coverage and the id need: llvmpipe sets up and
// interpolates every output of the vertex shader for each of a card's triangles and stamps.
struct CardDepthOut {
    @builtin(position) position: vec4<f32>,
    @location(0) card_uv: vec2<f32>,
    // x: the instance; y: the view nearest the eye (the card's), and the view nearest the sun
    // << 16.
    @location(1) @interpolate(flat) id: vec2<u32>,
    // x: the tree's mip level, y: its distance from the eye, z: its bounding radius (metres).
    @location(2) @interpolate(flat) tree: vec3<f32>,
};

@vertex
fn vs_card_depth(@builtin(vertex_index) k: u32, @builtin(instance_index) instance: u32, inst: InstanceIn) -> CardDepthOut {
    let sphere = instance_sphere(inst);
    let view = eye_card_view(inst, sphere);
    let sun = sun_view_weights(inst.yaw);
    let c = card_corner(k, inst, sphere, view);
    var out: CardDepthOut;
    out.position = c.clip;
    out.card_uv = c.uv;
    out.id = vec2<u32>(instance, view | (sun.views[nearest_view(sun)] << 16u));
    out.tree = vec3<f32>(c.lod, length(sphere.xyz), sphere.w);
    return out;
}

// What the light pass needs of a billboard's pixel, besides its depth: x the instance (of the
// species the stencil names), y the views as `CardDepthOut::id.y`, z the card's image point
// (pack2x16unorm), w the whole mip level read (bitcast f32).
struct CardIdOut {
    @location(1) id: vec4<u32>,
};

// Where the view nearest the eye covers the card (the card lies in its plane, so the card's
// own image point is where the billboard reads it), at the whole level `whole_level` picks.
@fragment
fn fs_card_depth(in: CardDepthOut) -> CardIdOut {
    if (crossfade_discards_at(in.position.xy, in.tree.y, in.tree.z) || faded_out(in.position.xy, in.tree.y)) {
        discard;
    }
    let level = whole_level(in.tree.x, in.card_uv);
    if (textureSampleLevel(lf_colour, lf_sampler, in.card_uv, i32(in.id.y & 0xffffu), level).a < alpha_cut(in.tree.x)) {
        discard;
    }
    return CardIdOut(vec4<u32>(in.id, pack2x16unorm(in.card_uv), bitcast<u32>(level)));
}

// The instances as the light pass reads them; the layout of `InstanceIn` (and `TreeInstance`).
struct StoredInstance {
    base: vec3<f32>,
    height: f32,
    yaw: vec2<f32>,
    spacing: f32,
    ground: u32,
};

// The light pass's inputs (group 1): the scene's depth, the billboards' ids and the species'
// billboard instances they index.
@group(1) @binding(0) var card_depth: texture_depth_2d;
@group(1) @binding(1) var card_ids: texture_2d<u32>;
@group(1) @binding(2) var<storage, read> card_instances: array<StoredInstance>;

@vertex
fn vs_card_light(@builtin(vertex_index) index: u32) -> FullScreenOut {
    return full_screen_vertex(index);
}

// The billboard's colour and occlusion where the card's view holds them, lit as `shade` lights
// a billboard, at the card's point the depth holds (the point of the billboard's plane the ray
// meets).
@fragment
fn fs_card_light(pixel: FullScreenOut) -> @location(0) vec4<f32> {
    let texel = vec2<i32>(pixel.position.xy);
    let id = textureLoad(card_ids, texel, 0);
    let p = frame.inv_view_proj * vec4<f32>(pixel.ndc, textureLoad(card_depth, texel, 0), 1.0);
    let rel = p.xyz / p.w;
    let stored = card_instances[id.x];
    let inst = InstanceIn(stored.base, stored.height, stored.yaw, stored.spacing, stored.ground);
    let sphere = instance_sphere(inst);
    let uv = unpack2x16unorm(id.z);
    let lod = bitcast<f32>(id.w);
    let view = i32(id.y & 0xffffu);
    let colour = textureSampleLevel(lf_colour, lf_sampler, uv, view, lod);
    // Colour, depth and δ premultiplied by coverage (src/lightfield/textures.rs
    // `premultiplied`).
    let data = textureSampleLevel(lf_data, lf_sampler, uv, view, lod).xy / max(colour.a, 1e-4);
    let albedo = colour.rgb / max(colour.a, 1e-4);
    // The depth holds the card's plane through the centre; the pixel is lit where the card's
    // view saw the surface, which lies off the plane along the view's axis: lit there, the
    // sun's path to a crown's sunlit front is nil, not half the crown, and a distant stand
    // reads as the canopy layer's crowns, lit on the side they show.
    let local = unrotate_yaw(rel - sphere.xyz, inst.yaw) / sphere.w + surface_offset(data.x, u32(view));
    let path = view_light_path(local, id.y >> 16u, lod).x * species.sphere.w;
    let ground = unpack_ground(inst.ground);
    let tree = vec2<f32>(inst.base.z + inst.height, inst.spacing);
    let surface = sphere.xyz + rotate_yaw(local * sphere.w, inst.yaw);
    return light_point(albedo, clamp(data.y, 0.0, 1.0), surface, path, sphere.w, tree, ground);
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
