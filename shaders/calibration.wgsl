// The bench's calibration workload (`sylva bench`): a fixed full-screen pass with a known mix
// of work, standing in for the forest's per-pixel reconstruction loops. Per pixel: 8
// dependent filtered fetches from a mip-mapped 2D array (each fetch's coordinates depend on
// the one before, as the iterative and ray-cast steps do) and about 12 arithmetic operations
// and one exp2 and one sin per fetch. Its time says how fast this machine runs shaders at
// this moment; the bench divides every pass's time by it. Never change it without
// re-blessing every baseline: its time is the unit all stored times are in. It is
// self-contained on purpose (its own full-screen triangle, no shared include), so that no
// edit to the renderer's shader files can change the unit.

@group(0) @binding(0) var noise: texture_2d_array<f32>;
@group(0) @binding(1) var noise_sampler: sampler;

struct CalibrationOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> CalibrationOut {
    // Vertices (-1,-1), (3,-1), (-1,3) cover the target.
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    var out: CalibrationOut;
    out.position = vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

const FETCHES: u32 = 8u;

@fragment
fn fs_main(in: CalibrationOut) -> @location(0) vec4<f32> {
    var uv = in.uv;
    var acc = vec4<f32>(0.0);
    for (var i = 0u; i < FETCHES; i = i + 1u) {
        let t = textureSampleLevel(noise, noise_sampler, uv, i32(i & 3u), f32(i % 3u));
        acc = acc + t * (0.5 + 0.5 * sin(acc.yzwx * 3.1 + f32(i)));
        uv = fract(uv + t.xy * 0.37 + vec2<f32>(0.013, 0.029));
        acc = acc * 0.9 + exp2(-abs(acc.wzyx)) * 0.1;
    }
    return acc / f32(FETCHES);
}
