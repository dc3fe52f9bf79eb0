// Spherical light field impostors: per fragment of a proxy cube around each tree, find the
// point of the tree the eye ray sees from the three baked views nearest the eye direction.
//
// Local frame: the tree's bounding sphere is the unit sphere; view i sees it orthographically
// along -back_i; its texel (s, t) holds colour + coverage and (depth, occlusion), with
// depth_i(p) = (1 - p.back_i) / 2; Fang et al. eq. 2-3 project a point into view i (its
// matrix M_i) and read colour and depth there, as `sample_view` does.
// MODE picks the algorithm: 1 billboard, 2 iterative, 3 ray casting, 4 iterative-raycasting.
// The reconstructions themselves are in reconstruct.inc.wgsl; distant billboards on
// silhouette cards have pipelines of their own, in cards.inc.wgsl.

override MODE: u32 = 4u;
// Which side of the distance crossfades this pipeline draws: 0 every tree; 1 the main mode,
// fading out into the mid mode (species.mid) or, without one, into the far mode
// (species.lod.xy); 2 the far mode fading in; 3 the mid mode, fading in from the main mode and
// out into the far one (keep in sync with `Role`).
override ROLE: u32 = 0u;

// Keep in sync with `TreeInstance` in src/render/forest/mod.rs.
struct InstanceIn {
    @location(5) base: vec3<f32>,
    @location(6) height: f32,
    @location(7) yaw: vec2<f32>,
    // Spacing to the neighbours, metres (< 0: none).
    @location(8) spacing: f32,
    // The ground's normal under the tree, packed (`unpack_ground`).
    @location(9) ground: u32,
};

struct ProxyOut {
    @builtin(position) position: vec4<f32>,
    @location(0) rel_pos: vec3<f32>,
    @location(1) @interpolate(flat) centre: vec3<f32>,
    @location(2) @interpolate(flat) radius: f32,
    @location(3) @interpolate(flat) yaw: vec2<f32>,
    @location(4) @interpolate(flat) lod: f32,
    // x: camera-relative height of the tree's top; y: the spacing to its neighbours.
    @location(5) @interpolate(flat) tree: vec2<f32>,
    // The baked views around the directions from the tree to the eye and to the sun, and
    // their weights: the same for every pixel of a tree, so found once per vertex.
    @location(6) @interpolate(flat) eye_views: vec3<u32>,
    @location(7) @interpolate(flat) eye_weights: vec3<f32>,
    @location(8) @interpolate(flat) sun_views: vec3<u32>,
    @location(9) @interpolate(flat) sun_weights: vec3<f32>,
    // The ground's normal under the tree.
    @location(10) @interpolate(flat) ground: vec3<f32>,
};

// Corner `k` (0..36) of the cube [-1, 1]^3, triangles counter-clockwise seen from outside.
fn cube_corner(k: u32) -> vec3<f32> {
    let face = k / 6u;
    let axis = face % 3u;
    let sign = select(-1.0, 1.0, face < 3u);
    var corners = array<vec2<f32>, 6>(vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0));
    let corner = corners[k % 6u];
    // (u, v, n) right-handed per axis; a negative face swaps u and v to keep the winding.
    var c = corner;
    if (sign < 0.0) {
        c = corner.yx;
    }
    if (axis == 0u) {
        return vec3<f32>(sign, c.x, c.y);
    } else if (axis == 1u) {
        return vec3<f32>(c.y, sign, c.x);
    }
    return vec3<f32>(c.x, c.y, sign);
}

// The instance's bounding sphere: camera-relative centre (xyz) and radius (w), metres.
fn instance_sphere(inst: InstanceIn) -> vec4<f32> {
    let centre = inst.base + rotate_yaw(species.sphere.xyz * inst.height, inst.yaw);
    return vec4<f32>(centre, species.sphere.w * inst.height);
}

// The three baked views around the direction from the instance's sphere to the eye.
fn eye_view_weights(inst: InstanceIn, sphere: vec4<f32>) -> ViewWeights {
    return view_weights(species.counts.x, unrotate_yaw(-sphere.xyz, inst.yaw) / sphere.w);
}

// The proxy vertex at camera-relative `rel` of the instance with bounding sphere `sphere`,
// whose views around the eye and the sun are `eye` and `sun`.
fn proxy_vertex_seeing(inst: InstanceIn, sphere: vec4<f32>, rel: vec3<f32>, eye: ViewWeights, sun: ViewWeights) -> ProxyOut {
    var out: ProxyOut;
    out.position = frame.view_proj * vec4<f32>(rel, 1.0);
    out.rel_pos = rel;
    out.centre = sphere.xyz;
    out.radius = sphere.w;
    out.yaw = inst.yaw;
    out.lod = mip_level(sphere.xyz, sphere.w);
    out.ground = unpack_ground(inst.ground);
    out.tree = vec2<f32>(inst.base.z + inst.height, inst.spacing);
    out.eye_views = eye.views;
    out.eye_weights = eye.weights;
    out.sun_views = sun.views;
    out.sun_weights = sun.weights;
    return out;
}

// The proxy of a near impostor, vertex k of 36. Seen from at least PROXY_CARD_DISTANCE radii
// away, a card facing the eye through the sphere's centre, on vertices 0..6, the rest
// degenerate: it holds every point the reconstruction can find (`silhouette_bounds`), within
// the square that holds the sphere's outline (half side r·d/√(d² − r²), 1.15 r at most). Every
// pixel of the hybrid runs whole (it writes its depth, so no early test spares it), so each
// pixel the card leaves out is one reconstruction fewer. Nearer, where the eye may be inside,
// the cube's far faces.
const PROXY_CARD_DISTANCE: f32 = 2.0;
@vertex
fn vs_main(@builtin(vertex_index) k: u32, inst: InstanceIn) -> ProxyOut {
    let sphere = instance_sphere(inst);
    let eye = eye_view_weights(inst, sphere);
    let sun = sun_view_weights(inst.yaw);
    let d = length(sphere.xyz);
    if (d < PROXY_CARD_DISTANCE * sphere.w) {
        return proxy_vertex_seeing(inst, sphere, sphere.xyz + rotate_yaw(cube_corner(k) * sphere.w, inst.yaw), eye, sun);
    }
    let forward = sphere.xyz / d;
    var right = cross(forward, vec3<f32>(0.0, 0.0, 1.0));
    if (dot(right, right) < 1e-6) {
        right = cross(forward, vec3<f32>(1.0, 0.0, 0.0));
    }
    right = normalize(right);
    let up = cross(right, forward);
    let half_side = d / sqrt(d * d - sphere.w * sphere.w);
    let bounds = silhouette_bounds(inst, sphere, eye, right, up, forward);
    let lo = clamp(bounds.xz, vec2<f32>(-half_side), vec2<f32>(half_side));
    let hi = max(clamp(bounds.yw, vec2<f32>(-half_side), vec2<f32>(half_side)), lo);
    // Clockwise as the eye sees it: the pipeline keeps the faces turned away, as the cube's
    // far faces are.
    var corners = array<vec2<f32>, 6>(vec2(0.0, 0.0), vec2(1.0, 1.0), vec2(1.0, 0.0), vec2(0.0, 0.0), vec2(0.0, 1.0), vec2(1.0, 1.0));
    let c = select(vec2<f32>(0.0), mix(lo, hi, corners[min(k, 5u)]), k < 6u) * sphere.w;
    return proxy_vertex_seeing(inst, sphere, sphere.xyz + c.x * right + c.y * up, eye, sun);
}

// Where, on the plane through the sphere's centre facing the eye (axes `right`, `up`; in
// radii), the eye sees every point the reconstruction of this tree can find: x..y along right,
// z..w along up. A point found is one where some view `eye` weighs sees the tree at the
// tree's mip level or the next (the iterative methods blend the views there; ray casting stops
// where one of them does; the billboard reads the nearest), so it lies in that view's
// silhouette extent at one of the two levels (`lf_extents`: a sample outside it mixes only
// texels below every coverage cut) extruded through the sphere along the view's axis: a box
// of the view's frame. The bounds are those of the perspective images of the three boxes'
// corners from the eye, at d radii along -`forward`: a point p of the box lands at
// s·(p·right, p·up), s = d / (d + p·forward), with d ≥ PROXY_CARD_DISTANCE > √3, so every
// corner lies before the eye.
fn silhouette_bounds(inst: InstanceIn, sphere: vec4<f32>, eye: ViewWeights, right: vec3<f32>, up: vec3<f32>, forward: vec3<f32>) -> vec4<f32> {
    let d = length(sphere.xyz) / sphere.w;
    let lod = mip_level(sphere.xyz, sphere.w);
    var lo = vec2<f32>(1e9);
    var hi = vec2<f32>(-1e9);
    for (var i = 0u; i < 3u; i++) {
        let v = eye.views[i];
        let e = extent_over_levels(v, lod);
        let x = e.xy;
        let y = e.zw;
        // A view weighed 0 finds nothing; nor does one whose two levels hold no tree.
        if (eye.weights[i] <= 0.0 || x.x > x.y) {
            continue;
        }
        let f = lf_views[v];
        for (var corner = 0u; corner < 8u; corner++) {
            let local = select(x.x, x.y, (corner & 1u) != 0u) * f.right.xyz
                + select(y.x, y.y, (corner & 2u) != 0u) * f.up.xyz
                + select(-1.0, 1.0, (corner & 4u) != 0u) * f.back.xyz;
            let p = rotate_yaw(local, inst.yaw);
            let seen = vec2<f32>(dot(p, right), dot(p, up)) * (d / (d + dot(p, forward)));
            lo = min(lo, seen);
            hi = max(hi, seen);
        }
    }
    return vec4<f32>(lo.x, hi.x, lo.y, hi.y);
}

struct ImpostorOut {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

// Dithered crossfade between two modes: each pixel of a tree in a band is drawn by exactly
// one of the two, the farther one's share growing with distance. The tree switches to the far
// mode at the far distance (lod.x) or where its sphere shrinks below the far screen size
// (lod.y metres per metre of radius), whichever is nearer, and before that from the main mode
// to the mid mode where it shrinks below the mid screen size (mid.x); each band is the last
// fifth of its switch distance (the renderer's `FarSwitch`).
fn crossfade_discards(in: ProxyOut) -> bool {
    return crossfade_discards_at(in.position.xy, length(in.centre), in.radius);
}

// The same for pixel `pixel` of a tree `distance` metres from the eye, of bounding radius
// `radius` metres.
fn crossfade_discards_at(pixel: vec2<f32>, distance: f32, radius: f32) -> bool {
    if (ROLE == 0u) {
        return false;
    }
    // As `FarSwitch::distance_m` and `FarSwitch::mid_distance_m`: the bands never overlap.
    let far_m = min(species.lod.x, species.lod.y * radius);
    let mid_m = min(species.mid.x * radius, 0.8 * far_m);
    let far_fade = band_fade(distance, far_m);
    let mid_fade = band_fade(distance, mid_m);
    let noise = dither(pixel);
    if (ROLE == 1u) {
        return noise < select(far_fade, mid_fade, species.mid.y > 0.5);
    }
    if (ROLE == 2u) {
        return noise >= far_fade;
    }
    return noise >= mid_fade || noise < far_fade;
}

// How far a tree `distance` metres away is into the crossfade band of a switch at `switch_m`
// metres (its last fifth): 0 before it, 1 past it.
fn band_fade(distance: f32, switch_m: f32) -> f32 {
    return clamp((distance / switch_m - 0.8) / 0.2, 0.0, 1.0);
}

// Reconstructs the tree along the ray g_eye + t·g_ray (local frame), with the views `w`
// around `towards_viewer` (the direction from the tree to the eye).
fn trace(w: ViewWeights, towards_viewer: vec3<f32>) -> Hit {
    var miss: Hit;
    miss.found = false;

    // Where the ray crosses the sphere; the segment before the eye does not count.
    let b = dot(g_eye, g_ray);
    let c = dot(g_eye, g_eye) - 1.0;
    let disc = b * b - c;
    if (disc <= 0.0) {
        return miss;
    }
    let root = sqrt(disc);
    let t_in = max(-b - root, 0.0);
    let t_out = -b + root;
    if (t_out <= t_in) {
        return miss;
    }
    // E: the ray meets the plane through the centre facing the eye (clamped into the sphere).
    let towards_eye = clamp_to_hemisphere(towards_viewer);
    let facing = dot(g_ray, towards_eye);
    var t_start = 0.5 * (t_in + t_out);
    if (abs(facing) > 1e-6) {
        t_start = clamp(-dot(g_eye, towards_eye) / facing, t_in, t_out);
    }
    var h: Hit;
    if (MODE == 1u) {
        // The level the far mode's cards read, so that past the crossfade the two are one.
        let plane = billboard_plane(w);
        g_lod = whole_level(g_lod, view_uv(u32(plane.x), g_eye + max(plane.y, 0.0) * g_ray));
        h = reconstruct_billboard(w);
    } else if (MODE == 2u) {
        h = reconstruct_iterative(w, t_start, t_in, t_out);
    } else if (MODE == 3u) {
        h = reconstruct_raycast(w, t_in, t_out);
    } else {
        h = reconstruct_hybrid(w, t_start, t_in, t_out);
    }
    return h;
}

// Sets the ray of pixel `in` in the tree's local frame (bounding sphere = unit sphere).
fn begin_ray(in: ProxyOut) {
    g_eye = unrotate_yaw(-in.centre, in.yaw) / in.radius;
    g_ray = normalize(unrotate_yaw(in.rel_pos, in.yaw));
    g_lod = in.lod;
    g_alpha_cut = alpha_cut(in.lod);
}

// The whole mip level a billboard reads at image point `uv` of its view, for a tree at level
// `lod`: the level below the tree's or the one above, by a dither fixed to the card's texels,
// in proportion to how near each is (so that the two blend on average, a tree crosses from
// one to the next smoothly as it recedes, and the pattern stays on the tree as it moves across
// the screen). Trilinear filtering would read both, and llvmpipe skips the second only where
// every pixel of a stamp reads a whole level: so each of the card's fetches (its coverage in
// the coverage pass, its colour, occlusion and the sun's path in its light) costs about half
// as much.
fn whole_level(lod: f32, uv: vec2<f32>) -> f32 {
    let texels = f32(species.counts.w) * exp2(-floor(lod));
    return floor(lod + grid_noise(floor(uv * texels)));
}

// The lit colour of the tree point the ray met (`h`), and its clip-space position.
struct Shaded {
    colour: vec4<f32>,
    clip: vec4<f32>,
};

// `distant`: a billboard (the far mode), whose path is read from the view nearest the sun
// alone (a third of the fetches; a distant tree's pixels span a texel or more of the views).
fn shade(in: ProxyOut, h: Hit, distant: bool) -> Shaded {
    let albedo = h.colour.rgb / max(h.colour.a, 1e-4);
    let occlusion = clamp(h.occlusion / max(h.colour.a, 1e-4), 0.0, 1.0);
    let on_ray = g_eye + h.t * g_ray;
    // A billboard's hit is on its plane; it is lit where its view saw the surface, a crown's
    // front, not its middle (see `fs_card_light`). Its depth stays the plane's.
    let local = select(on_ray, on_ray + g_surface_shift, distant);
    let rel = in.centre + rotate_yaw(local * in.radius, in.yaw);
    // The sun's path through the crown to P_v, in tree heights (local units × radius).
    let sun_views = ViewWeights(in.sun_views, in.sun_weights);
    var path: f32;
    if (distant) {
        path = view_light_path(local, sun_views.views[nearest_view(sun_views)], g_lod).x * species.sphere.w;
    } else {
        path = light_path(local, sun_views, g_lod) * species.sphere.w;
    }
    var out: Shaded;
    out.colour = light_point(albedo, occlusion, rel, path, in.radius, in.tree, in.ground);
    out.clip = frame.view_proj * vec4<f32>(in.centre + rotate_yaw(on_ray * in.radius, in.yaw), 1.0);
    return out;
}

// The lit, hazed colour of a tree point at camera-relative `rel` with its albedo, occlusion δ
// and the sun's path through the crown (tree heights), of a tree of bounding radius `radius`
// metres (`tree`, `ground`: as `ProxyOut`'s).
fn light_point(albedo: vec3<f32>, occlusion: f32, rel: vec3<f32>, path: f32, radius: f32, tree: vec2<f32>, ground: vec3<f32>) -> vec4<f32> {
    let v_dot_l = dot(-normalize(rel), frame.sun_dir.xyz);
    // V(P_l): the sun's visibility where its ray enters the crown, a little outside it.
    let entry = rel + frame.sun_dir.xyz * (path * radius / species.sphere.w + 0.05 * radius);
    let height = radius / species.sphere.w;
    let lit = stand_lighting(tree.x - rel.z, tree.y, height, entry, -normalize(rel), ground);
    let radiance = forest_radiance(albedo, occlusion, path, v_dot_l, ground.z, lit.y, tree.y, lit.x);
    return vec4<f32>(tonemap(apply_haze(radiance, rel)), 1.0);
}

// The tree's lit colour at pixel `in`, and where the ray meets it; discards where the pixel
// is not the tree's or the crossfade gives it to another mode.
fn shade_pixel(in: ProxyOut) -> Shaded {
    if (crossfade_discards(in) || faded_out(in.position.xy, length(in.centre))) {
        discard;
    }
    begin_ray(in);
    let h = trace(ViewWeights(in.eye_views, in.eye_weights), g_eye);
    if (!h.found) {
        discard;
    }
    // The billboard mode is shaded as the distant billboards are, so that past the crossfade
    // band the far mode is exactly the billboard mode.
    return shade(in, h, MODE == 1u);
}

// A near tree writes the depth of the point its ray met, so that it meets its neighbours and
// the ground where its crown does.
@fragment
fn fs_main(in: ProxyOut) -> ImpostorOut {
    let shaded = shade_pixel(in);
    var out: ImpostorOut;
    out.colour = shaded.colour;
    out.depth = clamp(shaded.clip.z / shaded.clip.w, 0.0, 1.0);
    return out;
}

// A tree of the mid mode keeps its proxy card's depth, the plane through its centre facing
// the eye, as a distant billboard keeps its card's: a shader that writes no depth lets
// llvmpipe test depth before it runs and skip a group of pixels that nearer trees or the
// ground hide whole, where one that writes its depth reconstructs every pixel of every card
// (a dense stand seen from 300 m draws some 2,000 mid trees, stacked one behind another). The
// trees are drawn nearest first. A mid tree is 24-64 px tall: its crown meets its neighbours'
// along the planes between them, which at that size the eye does not tell apart.
@fragment
fn fs_early(in: ProxyOut) -> @location(0) vec4<f32> {
    return shade_pixel(in).colour;
}
