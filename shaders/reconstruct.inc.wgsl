// The reconstructions of a light field impostor along an eye ray (Fang et al. sec. 3): the
// views sampled at a ray point, and the billboard, iterative, ray-casting and hybrid
// algorithms that find where the ray meets the tree. Composed after impostor.wgsl, whose ray
// (`begin_ray`) and `trace` drive them.

// One baked view seen at a local point.
struct ViewSample {
    // Colour premultiplied by coverage, coverage in alpha.
    colour: vec4<f32>,
    // Depth (over coverage: the surface's own) and occlusion premultiplied by coverage.
    data: vec2<f32>,
    // depth_i(p) - stored depth: >= 0 when p is at or behind the view's surface.
    behind: f32,
    // Distance along the eye ray of the view's surface point on its axis through p.
    surface_t: f32,
};

var<private> g_eye: vec3<f32>;
var<private> g_ray: vec3<f32>;
var<private> g_lod: f32;
// Coverage above which a texel counts as tree. Mipmaps average coverage down, so a fixed 0.5
// would erase distant trees; the cut falls with the mip level to keep their silhouettes.
var<private> g_alpha_cut: f32;
// A billboard's hit lies on its plane through the centre; this is how far the surface that
// its view saw there lies off the plane, along the view's axis (local units): where it is lit.
var<private> g_surface_shift: vec3<f32>;

fn sample_view(view: u32, t: f32) -> ViewSample {
    let f = lf_views[view];
    let p = g_eye + t * g_ray;
    let uv = view_uv(view, p);
    var s: ViewSample;
    s.colour = textureSampleLevel(lf_colour, lf_sampler, uv, i32(view), g_lod);
    s.data = textureSampleLevel(lf_data, lf_sampler, uv, i32(view), g_lod).xy;
    // Depth is premultiplied by coverage like colour (src/lightfield/textures.rs
    // `premultiplied`): over the filtered coverage it is the covered texels' own, where the
    // texel is tree at all (below the cut `behind` is set apart).
    s.data.x = s.data.x / max(s.colour.a, 1e-4);
    let z = dot(p, f.back.xyz);
    s.behind = (0.5 - 0.5 * z) - s.data.x;
    if (s.colour.a < g_alpha_cut) {
        // Nothing there: the ray is in front of everything this view saw.
        s.behind = -1.0;
    }
    // The surface along the view axis through p sits at z_s = 1 - 2D: the depth read back as a
    // distance, as eq. 4 does with `color.w * 2`.
    s.surface_t = t + ((1.0 - 2.0 * s.data.x) - z) * dot(f.back.xyz, g_ray);
    return s;
}

// Coverage of view `view` at ray point t, three mip levels coarser than the pixel's.
fn coarse_coverage(view: u32, t: f32) -> f32 {
    let uv = view_uv(view, g_eye + t * g_ray);
    return textureSampleLevel(lf_colour, lf_sampler, uv, i32(view), g_lod + 3.0).a;
}

// The result of a reconstruction: where the ray meets the tree, and what it looks like.
struct Hit {
    found: bool,
    t: f32,
    colour: vec4<f32>,
    occlusion: f32,
};

// Blend of the three views at one point of the ray (the iterative methods' colour, eq. 6).
// Occlusion is stored and accumulated premultiplied by coverage, like colour.
fn blend_at(w: ViewWeights, t: f32) -> Hit {
    var h: Hit;
    h.t = t;
    h.colour = vec4<f32>(0.0);
    h.occlusion = 0.0;
    for (var i = 0u; i < 3u; i++) {
        let s = sample_view(w.views[i], t);
        h.colour += w.weights[i] * s.colour;
        h.occlusion += w.weights[i] * s.data.y;
    }
    h.found = h.colour.a >= g_alpha_cut;
    return h;
}

// Which of the three views (0..3) has the largest weight: the one nearest the direction.
fn nearest_view(w: ViewWeights) -> u32 {
    var best = 0u;
    for (var i = 1u; i < 3u; i++) {
        if (w.weights[i] > w.weights[best]) {
            best = i;
        }
    }
    return best;
}

// Coverage above which a texel counts as tree at mip level `lod` (see g_alpha_cut). The
// billboards' tapered cards are fitted to it: keep in sync with src/lightfield/silhouette.rs.
fn alpha_cut(lod: f32) -> f32 {
    return mix(0.5, 0.15, clamp(lod / 4.0, 0.0, 1.0));
}

// Billboard (the related work's baseline): the nearest view on the plane through the centre
// facing that view; no depth. Returns the view and where the ray meets its plane (t < 0:
// the ray runs along it and sees nothing).
fn billboard_plane(w: ViewWeights) -> vec2<f32> {
    let view = w.views[nearest_view(w)];
    let back = lf_views[view].back.xyz;
    let denom = dot(g_ray, back);
    if (abs(denom) < 1e-6) {
        return vec2<f32>(f32(view), -1.0);
    }
    return vec2<f32>(f32(view), -dot(g_eye, back) / denom);
}

// Where the surface that view `view` saw at a point of its plane through the centre lies,
// from that plane, along the view's axis, for the depth read there (over coverage): the
// surface sits at z = 1 - 2·depth (as `sample_view`'s `surface_t`).
fn surface_offset(depth: f32, view: u32) -> vec3<f32> {
    return (1.0 - 2.0 * depth) * lf_views[view].back.xyz;
}

fn reconstruct_billboard(w: ViewWeights) -> Hit {
    let plane = billboard_plane(w);
    var h: Hit;
    h.found = false;
    if (plane.y < 0.0) {
        return h;
    }
    let s = sample_view(u32(plane.x), plane.y);
    g_surface_shift = surface_offset(s.data.x, u32(plane.x));
    h.found = s.colour.a >= g_alpha_cut;
    h.t = plane.y;
    h.colour = s.colour;
    h.occlusion = s.data.y;
    return h;
}

// Iterative reconstruction (Todt et al.; Fang et al. sec. 3.1, eq. 2-5): project the estimate into the
// three views, read their depths, move the estimate to the weighted mean of their surface
// points along the ray; stop when it moves less than the tolerance or after the most
// iterations. Unlike the paper, a view that sees nothing at the estimate (depth = background)
// gets no vote and the others' weights are renormalised: its "surface" would be the far side
// of the sphere, which drags the estimate off the tree; measured, this lowers the error at no
// cost. Returns (t_j, t_{j-1}); t stays inside [t_in, t_out], so it cannot diverge, and the
// loop is bounded, so an estimate oscillating between two depths simply stops.
fn iterate(w: ViewWeights, t_start: f32, t_in: f32, t_out: f32) -> vec2<f32> {
    var t = t_start;
    var previous = t_start;
    // At least one turn (the scenario asks for 1-16), and the bound joins the convergence
    // test in one break: see UNIFORM_BRANCHES in frame.inc.wgsl.
    var k = 0u;
    loop {
        var next = 0.0;
        var total = 0.0;
        for (var i = 0u; i < 3u; i++) {
            let s = sample_view(w.views[i], t);
            if (s.colour.a >= g_alpha_cut) {
                next += w.weights[i] * s.surface_t;
                total += w.weights[i];
            }
        }
        if (total <= 0.0) {
            break;
        }
        previous = t;
        t = clamp(next / total, t_in, t_out);
        k++;
        if ((abs(t - previous) < species.params.x) | (k >= species.counts.y)) {
            break;
        }
    }
    return vec2<f32>(t, previous);
}

fn reconstruct_iterative(w: ViewWeights, t_start: f32, t_in: f32, t_out: f32) -> Hit {
    return blend_at(w, iterate(w, t_start, t_in, t_out).x);
}

// Ray casting (Todt et al.; Fang et al. sec. 3.2, eq. 7-8): march from t_from to t_to in equal steps; a
// view hits where the point crosses its stored surface: from in front to at most `slack`
// behind it (or, marching backwards from at most `slack` behind, to in front). Entering the
// region behind a surface from the side (deeper than `slack` at once) is no hit: that view
// cannot see the point. The hit is refined by interpolating between the last two steps.
// Views that never hit are dropped and the others' weights renormalised (sec. 3.2).
fn march(w: ViewWeights, t_from: f32, t_to: f32, steps: u32, start_in_front: bool) -> Hit {
    var hit_t = vec3<f32>(0.0);
    var hit = vec3<bool>(false, false, false);
    var previous: vec3<f32>;
    var start_behind: vec3<bool>;
    let dt = (t_to - t_from) / f32(steps);
    // A step moves a point by at most |dt| / 2 in any view's depth; one texel of slack more.
    let slack = 0.5 * abs(dt) + 2.0 / f32(species.counts.w);
    for (var i = 0u; i < 3u; i++) {
        previous[i] = sample_view(w.views[i], t_from).behind;
        start_behind[i] = previous[i] >= 0.0 && !start_in_front;
        if (start_in_front) {
            previous[i] = min(previous[i], -1e-6);
        }
    }
    // At least one step (every caller asks for one or more), and the bound joins the test for
    // every view's hit in one break: see UNIFORM_BRANCHES in frame.inc.wgsl.
    var k = 1u;
    loop {
        let t = t_from + f32(k) * dt;
        for (var i = 0u; i < 3u; i++) {
            if (hit[i]) {
                continue;
            }
            let g = sample_view(w.views[i], t).behind;
            if ((g >= 0.0) != start_behind[i]) {
                // The sample on the behind side must lie just behind the surface.
                let behind_side = select(g, previous[i], start_behind[i]);
                let front_side = select(previous[i], g, start_behind[i]);
                if (behind_side <= slack) {
                    // Interpolate g linearly between the steps; an empty texel (g = -1) on
                    // the front side gives no slope, so the hit stays at the covered step.
                    var f = 1.0;
                    if (front_side > -1.0) {
                        f = clamp(previous[i] / (previous[i] - g), 0.0, 1.0);
                    } else if (start_behind[i]) {
                        f = 0.0;
                    }
                    hit_t[i] = t - dt + f * dt;
                    hit[i] = true;
                } else if (start_behind[i]) {
                    // Left the region behind this view's surface through its side: no hit.
                    start_behind[i] = false;
                }
            }
            previous[i] = g;
        }
        if (all(hit) | (k >= steps)) {
            break;
        }
        k++;
    }
    var h: Hit;
    var total = 0.0;
    h.t = 0.0;
    h.colour = vec4<f32>(0.0);
    h.occlusion = 0.0;
    for (var i = 0u; i < 3u; i++) {
        if (hit[i]) {
            let s = sample_view(w.views[i], hit_t[i]);
            total += w.weights[i];
            h.t += w.weights[i] * hit_t[i];
            h.colour += w.weights[i] * s.colour;
            h.occlusion += w.weights[i] * s.data.y;
        }
    }
    h.found = total > 0.0;
    if (h.found) {
        h.t /= total;
        h.colour /= total;
        h.occlusion /= total;
        h.found = h.colour.a > 0.0;
    }
    return h;
}

fn reconstruct_raycast(w: ViewWeights, t_in: f32, t_out: f32) -> Hit {
    return march(w, t_in, t_out, species.counts.z, true);
}

// Iterative-raycasting (Fang et al., sec. 3.3, eq. 9): iterate; if the three views' surface
// points agree within the threshold (the largest of the three gaps, eq. 9), the iterative answer
// stands; otherwise ray-cast from the last
// estimate E_j, first in the direction E_{j-1} -> E_j, then, if that finds nothing, the other
// way, with ray casting's step length.
fn reconstruct_hybrid(w: ViewWeights, t_start: f32, t_in: f32, t_out: f32) -> Hit {
    let est = iterate(w, t_start, t_in, t_out);
    let t = est.x;
    // The views agree when all of them see nothing at the estimate (the ray misses: the
    // iterative answer, a discard, stands), or all see a surface within the threshold of it.
    // Any other case (a silhouette, a concavity, a ghost) is ray-cast.
    var disagreement = 0.0;
    var seen = 0u;
    var weighted = 0u;
    for (var i = 0u; i < 3u; i++) {
        if (w.weights[i] > 0.0) {
            let s = sample_view(w.views[i], t);
            weighted += 1u;
            if (s.colour.a >= g_alpha_cut) {
                seen += 1u;
                disagreement = max(disagreement, abs(s.surface_t - t));
            }
        }
    }
    if (seen == 0u) {
        // Nothing at the estimate: a miss, unless the ray passes near the tree in some view.
        // A mip level 3 steps coarser is the silhouette dilated by ~8 texels: any coverage
        // there where the iteration started or ended means the ray may cross a thin or
        // silhouette part the iteration slid off, which ray casting then finds.
        var near = 0.0;
        for (var i = 0u; i < 3u; i++) {
            near = max(near, coarse_coverage(w.views[i], t_start));
            near = max(near, coarse_coverage(w.views[i], t));
        }
        if (near <= 0.0) {
            var miss: Hit;
            miss.found = false;
            return miss;
        }
    }
    if (seen > 0u && seen == weighted && disagreement < species.params.y) {
        return blend_at(w, t);
    }
    let chord = max(t_out - t_in, 1e-6);
    let forward = est.x >= est.y;
    var first_end = t_in;
    var second_end = t_out;
    if (forward) {
        first_end = t_out;
        second_end = t_in;
    }
    // Never more steps than a full ray cast; clamp before converting, so that no value of
    // t (even NaN) can ask for an unbounded loop.
    let max_steps = f32(species.counts.z);
    let n1 = u32(clamp(ceil(abs(first_end - t) / chord * max_steps), 1.0, max_steps));
    var h = march(w, t, first_end, n1, false);
    if (!h.found) {
        let n2 = u32(clamp(ceil(abs(second_end - t) / chord * max_steps), 1.0, max_steps));
        h = march(w, t, second_end, n2, false);
    }
    return h;
}
