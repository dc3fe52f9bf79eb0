// The hemi-octahedral view layout on the GPU: the twin of src/lightfield/views.rs (keep the
// two in sync; a compute test compares them on the adapter).

struct ViewWeights {
    views: vec3<u32>,
    weights: vec3<f32>,
};

// Index of lattice point (i, j), |i| + |j| <= n: rows j = -n..n, each row i ascending.
fn view_index(n: i32, i: i32, j: i32) -> u32 {
    let k = j + n;
    var offset: i32;
    if (k <= n) {
        offset = k * k;
    } else {
        offset = (n + 1) * (n + 1) + (k - n - 1) * (3 * n + 1 - k);
    }
    return u32(offset + i + (n - abs(j)));
}

// Below the horizon a direction is pushed onto the equator; straight down becomes east.
fn clamp_to_hemisphere(d: vec3<f32>) -> vec3<f32> {
    if (d.z >= 0.0) {
        let l = length(d);
        if (l < 1e-30) {
            return vec3<f32>(0.0, 0.0, 1.0);
        }
        return d / l;
    }
    let h = vec3<f32>(d.xy, 0.0);
    if (dot(h, h) < 1e-24) {
        return vec3<f32>(1.0, 0.0, 0.0);
    }
    return normalize(h);
}

// The three views around direction `dir` and their barycentric weights (>= 0, sum 1).
fn view_weights(n: u32, dir: vec3<f32>) -> ViewWeights {
    let d = clamp_to_hemisphere(dir);
    let nf = f32(n);
    let ni = i32(n);
    let p = d.xy / (abs(d.x) + abs(d.y) + d.z) * nf;
    let sx = select(1, -1, p.x < 0.0);
    let sy = select(1, -1, p.y < 0.0);
    let a = min(abs(p.x), nf);
    let b = min(abs(p.y), nf);
    var i = min(i32(floor(a)), ni - 1);
    var j = min(i32(floor(b)), ni - 1);
    // On the diamond's edge (a + b = n) the lower-left triangle of cell (i, j) would reach
    // outside: step back one cell, where the point is that triangle's far edge.
    if (i + j > ni - 1) {
        if (i > 0) {
            i -= 1;
        } else {
            j -= 1;
        }
    }
    let fu = a - f32(i);
    let fv = b - f32(j);
    var out: ViewWeights;
    // The upper-right triangle exists only inside the diamond: i + j + 2 <= n.
    if (fu + fv > 1.0 && i + j + 2 <= ni) {
        out.views = vec3<u32>(view_index(ni, sx * (i + 1), sy * (j + 1)), view_index(ni, sx * (i + 1), sy * j), view_index(ni, sx * i, sy * (j + 1)));
        out.weights = vec3<f32>(fu + fv - 1.0, 1.0 - fv, 1.0 - fu);
    } else {
        let w0 = max(1.0 - fu - fv, 0.0);
        var scale = 0.0;
        if (fu + fv > 0.0) {
            scale = (1.0 - w0) / (fu + fv);
        }
        out.views = vec3<u32>(view_index(ni, sx * i, sy * j), view_index(ni, sx * (i + 1), sy * j), view_index(ni, sx * i, sy * (j + 1)));
        out.weights = vec3<f32>(w0, fu * scale, fv * scale);
    }
    return out;
}
