// A species' light field and its parameters, shared by the impostors (which reconstruct
// trees from it) and the tree meshes (which read the light's path through the crown from it,
// so that both are lit alike). Group 2: the light field; group 3: the species.

// Keep in sync with `ViewFrame` in src/lightfield/textures.rs.
struct ViewFrame {
    right: vec4<f32>,
    up: vec4<f32>,
    back: vec4<f32>,
};

@group(2) @binding(0) var lf_colour: texture_2d_array<f32>;
@group(2) @binding(1) var lf_data: texture_2d_array<f32>;
@group(2) @binding(2) var lf_sampler: sampler;
@group(2) @binding(3) var<storage, read> lf_views: array<ViewFrame>;
// Per view, then per mip level: the box where the level can read as tree, in the view's plane
// (bounding radius 1): right from x to y, up from z to w; empty (x > y) for none
// (`silhouette_extent` in src/lightfield/silhouette.rs). The near and mid trees' cards extrude it.
@group(2) @binding(4) var<storage, read> lf_extents: array<vec4<f32>>;

// Per view, then per mip level: the card a distant billboard of that level is drawn on, a
// trapezoid in the view's plane holding what that level and the next can read as tree
// (`TaperedCard` in src/lightfield/silhouette.rs): its bottom edge at up = y.x from right = x.x
// to x.y, its top edge at y.y from x.z to x.w; all zero for none.
struct TaperedCard {
    x: vec4<f32>,
    y: vec4<f32>,
};
@group(2) @binding(5) var<storage, read> lf_cards: array<TaperedCard>;

// Corner k (of 4: bottom left, bottom right, top right, top left) of the card of view `v` for a
// tree at level `lod`, in the view's plane (bounding radius 1).
fn tapered_card_corner(v: u32, lod: f32, k: u32) -> vec2<f32> {
    let levels = countTrailingZeros(species.counts.w) + 1u;
    let card = lf_cards[v * levels + min(u32(lod), levels - 1u)];
    var x = array<f32, 4>(card.x.x, card.x.y, card.x.w, card.x.z);
    return vec2<f32>(x[k % 4u], select(card.y.x, card.y.y, (k % 4u) >= 2u));
}

// The extent of view `v` (as `lf_extents`) over the mip level of a tree at level `lod` and
// the next: a tree read at either lies inside it. Empty (x > y) when both are.
fn extent_over_levels(v: u32, lod: f32) -> vec4<f32> {
    let levels = countTrailingZeros(species.counts.w) + 1u;
    let fine = min(u32(lod), levels - 1u);
    let a = lf_extents[v * levels + fine];
    let b = lf_extents[v * levels + min(fine + 1u, levels - 1u)];
    return vec4<f32>(min(a.x, b.x), max(a.y, b.y), min(a.z, b.z), max(a.w, b.w));
}

// Keep in sync with `SpeciesUniforms` in src/render/forest.rs.
struct Species {
    // xyz: bounding sphere centre in model units (tree height 1); w: its radius.
    sphere: vec4<f32>,
    // x: lattice N, y: most iterations, z: ray steps across the sphere, w: view resolution.
    counts: vec4<u32>,
    // x: iteration tolerance, y: hybrid threshold, z: radians per pixel, w: the crowns'
    // optical depth towards the sun per (tree height / spacing)², a(θ_l) / cos θ_l (see
    // `stand_lighting`).
    params: vec4<f32>,
    // x: the far distance (metres); y: metres of distance per metre of bounding radius at
    // which a tree is too small on screen for the near mode (see `crossfade_discards`);
    // z, w: where the scattered forest starts and ends fading out (w = 0: no fade).
    lod: vec4<f32>,
    // The crowns' silhouette area at height 1 seen at zenith cosine μ: x + y·μ + z·μ²
    // (`FarField::area_fit`, src/lightfield/far_field.rs).
    area: vec4<f32>,
    // x: metres of distance per metre of bounding radius at which a tree is too small on
    // screen for the main mode and takes the mid mode; y: 1 where the mid mode is drawn (the
    // main mode then fades out into it), 0 where not.
    mid: vec4<f32>,
};
@group(3) @binding(0) var<uniform> species: Species;

// Clockwise rotation by the tree's yaw (model north turns to the yaw heading), and back.
fn rotate_yaw(p: vec3<f32>, cs: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(cs.x * p.x + cs.y * p.y, -cs.y * p.x + cs.x * p.y, p.z);
}
fn unrotate_yaw(p: vec3<f32>, cs: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(cs.x * p.x - cs.y * p.y, cs.y * p.x + cs.x * p.y, p.z);
}

// Mip level of a tree whose sphere (radius in metres) is centred at camera-relative `centre`:
// baked texels per screen pixel at its distance, so small trees do not shimmer.
fn mip_level(centre: vec3<f32>, radius: f32) -> f32 {
    let texels_per_unit = f32(species.counts.w) * 0.5;
    let local_per_pixel = species.params.z * length(centre) / radius;
    return max(log2(max(local_per_pixel * texels_per_unit, 1e-6)), 0.0);
}

// A stable dither threshold per pixel of the picture (`pixel` in the target, as
// @builtin(position) gives it; the picture's own pixels count from its viewport's corner, so
// that a view in a viewport dithers as it does alone).
fn dither(pixel: vec2<f32>) -> f32 {
    return grid_noise(pixel - frame.pixel_origin.xy);
}

// Whether a pixel of a tree at `distance` metres is dithered away as the forest fades out
// towards its edge, so the streamed forest ends softly instead of along a line.
fn faded_out(pixel: vec2<f32>, distance: f32) -> bool {
    let fade = clamp((distance - species.lod.z) / max(species.lod.w - species.lod.z, 1e-3), 0.0, 1.0);
    // `&`, not `&&`: no branch on the uniform alone (UNIFORM_BRANCHES in frame.inc.wgsl).
    return (species.lod.w > 0.0) & (dither(pixel) < fade);
}

// Texture coordinates of local point p in view `view`.
fn view_uv(view: u32, p: vec3<f32>) -> vec2<f32> {
    let f = lf_views[view];
    return vec2<f32>(dot(p, f.right.xyz) * 0.5 + 0.5, 0.5 - dot(p, f.up.xyz) * 0.5);
}

// The three views around the sun's direction in the local frame of a tree of yaw `yaw`.
fn sun_view_weights(yaw: vec2<f32>) -> ViewWeights {
    return view_weights(species.counts.x, unrotate_yaw(frame.sun_dir.xyz, yaw));
}

// Length of the sun's path through the crown to local point p (bounding radius 1), from the
// three views `w` nearest the sun direction l (sun_view_weights): each view looking along -l stores where the sun
// ray first meets the tree; the path is how far p lies behind that (Fang et al. sec. 4: one
// iterative step in the light's views gives P_l; this is |P_l - P_v|). Views that see
// nothing there give no path.
fn light_path(p: vec3<f32>, w: ViewWeights, lod: f32) -> f32 {
    var path = 0.0;
    var total = 0.0;
    for (var i = 0u; i < 3u; i++) {
        let seen = view_light_path(p, w.views[i], lod);
        path += w.weights[i] * seen.x;
        total += w.weights[i] * seen.y;
    }
    return select(0.0, path / total, total > 0.0);
}

// The path to p as view `v` alone sees it (x), and whether it sees the tree there (y, 0 or 1).
fn view_light_path(p: vec3<f32>, v: u32, lod: f32) -> vec2<f32> {
    let uv = view_uv(v, p);
    let colour = textureSampleLevel(lf_colour, lf_sampler, uv, i32(v), lod);
    // Premultiplied by coverage, as colour (src/lightfield/textures.rs `premultiplied`).
    let depth = textureSampleLevel(lf_data, lf_sampler, uv, i32(v), lod).x / max(colour.a, 1e-4);
    if (colour.a < 0.25) {
        return vec2<f32>(0.0);
    }
    // z of the first surface the sun meets, against p's own z along the view axis.
    let entry = 1.0 - 2.0 * depth;
    return vec2<f32>(max(entry - dot(p, lf_views[v].back.xyz), 0.0), 1.0);
}

// The sun's visibility (x) and the depth below the tops for the sky's share (y, metres) of a
// tree point `depth_m` below the top of a tree `height_m` tall in a stand `spacing_m` apart
// (< 0: a tree alone) on ground of normal `ground`, whose sun ray enters the crown at `entry`,
// seen along `to_eye`. The near shadow cascade holds the neighbours' shade: there the point's
// own. Beyond it (the far map's texels are metres across) the stand's expected shade and depth
// over the crown points the eye sees (`stand_statistics`), which the terrain's canopy layer
// draws past the trees, so that near and far read the same statistics; the far map's large
// shadows (hills) still apply.
fn stand_lighting(depth_m: f32, spacing_m: f32, height_m: f32, entry: vec3<f32>, to_eye: vec3<f32>, ground: vec3<f32>) -> vec2<f32> {
    let map = map_visibility(entry);
    if (spacing_m <= 0.0) {
        return vec2<f32>(map.x, depth_m);
    }
    let per_stand = height_m * height_m / (spacing_m * spacing_m);
    let mu = clamp(to_eye.z, 0.0, 1.0);
    // Both depths through the crown layer sheared onto the slope (`slab_path`); the sun's
    // a(θ) / cos θ (species.params.w, src/render/forest/prepare.rs) is for flat ground.
    let l = frame.sun_dir.xyz;
    let tau_v = max(species.area.x + mu * (species.area.y + mu * species.area.z), 0.0) * slab_path(ground, to_eye) * per_stand;
    let tau_l = species.params.w * max(l.z, 0.05) * slab_path(ground, l) * per_stand;
    let k = stand_separation(to_eye, l, ground, species.area.x + species.area.y + species.area.z);
    let stats = stand_statistics(tau_v, tau_l, k);
    return vec2<f32>(map.x * mix(stats.x, 1.0, map.y), mix(stats.y * height_m, depth_m, map.y));
}
