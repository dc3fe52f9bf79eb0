//! Each mode's error by the tree's size on screen: the bench tree rendered so that its bounding
//! sphere spans a given number of pixels, against the mesh rendered at four times the
//! resolution and box-filtered down (the colour a pixel should have, coverage included). This
//! is what `ImpostorParams::far_below_px` is chosen from: below the size where the cheap mode's
//! error meets the costly one's, the costly one buys nothing a viewer can see.

use super::bench::{bench_scene, side_for_span, view_from, Bench, Capture};
use super::{directions, ReportOptions};
use crate::gpu::GpuContext;
use crate::lightfield::LightFieldBake;
use crate::scenario::{ImpostorParams, RenderDesc, TreeMode};
use crate::scene::{Scene, Species};
use serde::Serialize;

/// Screen sizes measured: pixels across the tree's bounding sphere.
pub const SIZES_PX: [u32; 6] = [12, 24, 48, 96, 192, 384];
/// The sizes of a quick report.
pub const QUICK_SIZES_PX: [u32; 3] = [24, 48, 96];
/// The reference's supersampling, per axis.
pub const SUPERSAMPLE: u32 = 4;

/// One mode at one screen size, averaged over the report's directions.
#[derive(Debug, Clone, Serialize)]
pub struct SizeRow {
    /// Species.
    pub species: String,
    /// Mode name ("geometry" is the mesh drawn at this size, without supersampling).
    pub mode: &'static str,
    /// Pixels across the bounding sphere.
    pub size_px: u32,
    /// Colour RMSE over the pixels either covers, 8-bit levels, both composited over black.
    pub rmse: f64,
    /// Median GPU ms of the forest pass.
    pub ms: f64,
}

/// Premultiplied linear-in-levels colour of each pixel of `c`, box-filtered by `factor`.
fn premultiplied(c: &Capture, factor: u32) -> Vec<[f64; 3]> {
    let (w, h) = (c.image.width() / factor, c.image.height() / factor);
    let n = f64::from(factor * factor);
    let mut out = vec![[0.0; 3]; (w * h) as usize];
    for (x, y, p) in c.image.enumerate_pixels() {
        let (ox, oy) = (x / factor, y / factor);
        if ox >= w || oy >= h {
            continue;
        }
        let a = f64::from(p[3]) / 255.0;
        let o = &mut out[(oy * w + ox) as usize];
        for k in 0..3 {
            o[k] += f64::from(p[k]) * a / n;
        }
    }
    out
}

/// RMSE between two premultiplied images over the pixels where either is not black.
fn rmse(reference: &[[f64; 3]], test: &[[f64; 3]]) -> f64 {
    let (mut sq, mut n) = (0.0, 0usize);
    for (a, b) in reference.iter().zip(test) {
        if a.iter().chain(b).all(|&v| v == 0.0) {
            continue;
        }
        n += 1;
        sq += (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
    }
    if n == 0 { 0.0 } else { (sq / (3 * n) as f64).sqrt() }
}

/// Measures every mode of `species` (of `scene`, with its light field `bake`) at each screen
/// size. The modes draw alone: the far-mode switch is off.
pub fn species_rows(ctx: &GpuContext, scene: &Scene, species: &Species, bake: &LightFieldBake, options: ReportOptions) -> Vec<SizeRow> {
    let dirs = directions(options.quick);
    let sizes: &[u32] = if options.quick { &QUICK_SIZES_PX } else { &SIZES_PX };
    let bscene = bench_scene(species, scene.bake, scene.render.clone());
    let mut rows = Vec::new();
    for &size_px in sizes {
        let side = side_for_span(size_px);
        let mut fine = Bench::new(ctx, side * SUPERSAMPLE);
        let mut bench = Bench::new(ctx, side);
        let mut renderer = bench.renderer(&bscene, std::slice::from_ref(bake));
        let set = |renderer: &mut crate::render::Renderer, mode: TreeMode| {
            let impostor = ImpostorParams { far_below_px: 0.0, mid_below_px: 0.0, far_mode: mode, ..scene.render.impostor };
            renderer.set_settings(&ctx.device, RenderDesc { trees: mode, impostor, ..scene.render.clone() });
        };
        set(&mut renderer, TreeMode::Geometry);
        let references: Vec<Vec<[f64; 3]>> =
            dirs.iter().map(|(_, d)| premultiplied(&fine.capture(&mut renderer, &bscene, &view_from(&bscene, *d), 1), SUPERSAMPLE)).collect();
        for mode in TreeMode::ALL {
            set(&mut renderer, mode);
            let (mut error, mut ms) = (0.0, 0.0);
            for ((_, d), reference) in dirs.iter().zip(&references) {
                let c = bench.capture(&mut renderer, &bscene, &view_from(&bscene, *d), options.repeats);
                error += rmse(reference, &premultiplied(&c, 1));
                ms += c.ms;
            }
            let n = dirs.len() as f64;
            rows.push(SizeRow { species: species.name.clone(), mode: mode.name(), size_px, rmse: error / n, ms: ms / n });
        }
    }
    rows
}

/// The markdown table of `rows`: one line per species and size, RMSE (GPU ms) per mode.
pub fn markdown(rows: &[SizeRow]) -> String {
    let mut out = format!(
        "RMSE in 8-bit levels against the mesh rendered at {SUPERSAMPLE}×{SUPERSAMPLE} supersampling and box-filtered (over black), by pixels across the tree's bounding sphere; GPU ms in brackets. \"geometry\" is the mesh drawn at that size.\n\n| species | px | {} |\n|---|---|{}\n",
        TreeMode::ALL.map(|m| m.name()).join(" | "),
        "---|".repeat(TreeMode::ALL.len())
    );
    let mut keys: Vec<(&str, u32)> = rows.iter().map(|r| (r.species.as_str(), r.size_px)).collect();
    keys.dedup();
    for (species, size) in keys {
        let cells: Vec<String> = TreeMode::ALL
            .iter()
            .map(|m| rows.iter().find(|r| r.species == species && r.size_px == size && r.mode == m.name()).map_or("–".into(), |r| format!("{:.2} ({:.3})", r.rmse, r.ms)))
            .collect();
        out += &format!("| {species} | {size} | {} |\n", cells.join(" | "));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn capture(side: u32, pixels: impl Fn(u32, u32) -> [u8; 4]) -> Capture {
        let image = image::RgbaImage::from_fn(side, side, |x, y| image::Rgba(pixels(x, y)));
        Capture { image, depth_m: vec![0.0; (side * side) as usize], ms: 0.0 }
    }

    #[test]
    fn the_reference_is_the_box_filtered_premultiplied_colour() {
        // A 4×4 image, its left half white and opaque, its right half transparent: filtered by
        // 4, one pixel half covered, at half the white.
        let c = capture(4, |x, _| if x < 2 { [255, 255, 255, 255] } else { [0, 0, 0, 0] });
        let p = premultiplied(&c, 4);
        assert_eq!(p.len(), 1);
        assert!(p[0].iter().all(|&v| (v - 127.5).abs() < 1e-9), "{p:?}");
    }

    #[test]
    fn rmse_counts_pixels_either_covers_and_nothing_else() {
        let reference = vec![[100.0; 3], [0.0; 3], [0.0; 3]];
        let test = vec![[110.0; 3], [20.0; 3], [0.0; 3]];
        // Two pixels count: errors 10 and 20 in each channel.
        assert!((rmse(&reference, &test) - (250.0f64).sqrt()).abs() < 1e-9);
        assert_eq!(rmse(&reference, &reference), 0.0);
        assert_eq!(side_for_span(48), 57);
        assert!((super::super::bench::sphere_span_px(57) - 48.0).abs() < 0.5);
    }
}
