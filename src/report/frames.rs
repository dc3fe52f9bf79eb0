//! `sylva report against-geometry`: whole frames of a flythrough drawn with impostors and with
//! the trees' meshes under the same lighting, and how far apart they are. This is the forest as
//! a pilot sees it, terrain, sky and shadows included, where `error-vs-time` sees one tree.

use crate::app::fly::Flight;
use crate::gpu::GpuContext;
use crate::scenario::TreeMode;
use crate::scene::Scene;
use serde::Serialize;
use std::path::Path;

/// One frame measured.
#[derive(Debug, Clone, Serialize)]
pub struct FrameError {
    /// Frame index in the flythrough.
    pub index: u64,
    /// Simulation time, seconds.
    pub sim_time_s: f64,
    /// Colour RMSE over the whole frame, 8-bit levels.
    pub rmse: f64,
    /// PSNR of that RMSE, dB.
    pub psnr: f64,
    /// Share of pixels whose colour differs by more than 8 levels in any channel.
    pub changed: f64,
}

/// The frames measured and their mean.
#[derive(Debug, Clone, Serialize)]
pub struct FramesReport {
    /// The scenario.
    pub scenario: String,
    /// Image size, pixels.
    pub size: [u32; 2],
    /// The mode measured against geometry.
    pub trees: &'static str,
    /// Each frame.
    pub frames: Vec<FrameError>,
    /// PSNR of the mean squared error over the frames, dB.
    pub mean_psnr: f64,
}

/// Colour RMSE (8-bit levels) between two frames of one size, and the share of pixels that
/// differ by more than 8 levels in a channel.
pub fn frame_rmse(a: &image::RgbaImage, b: &image::RgbaImage) -> (f64, f64) {
    let (mut sq, mut changed) = (0.0f64, 0usize);
    for (p, q) in a.pixels().zip(b.pixels()) {
        let mut far = false;
        for c in 0..3 {
            let d = f64::from(p[c]) - f64::from(q[c]);
            sq += d * d;
            far |= d.abs() > 8.0;
        }
        changed += usize::from(far);
    }
    let n = (a.width() * a.height()).max(1) as f64;
    ((sq / (3.0 * n)).sqrt(), changed as f64 / n)
}

/// PSNR of an RMSE in 8-bit levels (100 dB for identical frames).
pub fn psnr(rmse: f64) -> f64 {
    if rmse > 0.0 { 20.0 * (255.0 / rmse).log10() } else { 100.0 }
}

/// The indices of `count` frames spread evenly over `frame_count` (first and last included).
pub fn spread(frame_count: u64, count: u32) -> Vec<u64> {
    let last = frame_count.saturating_sub(1);
    let count = u64::from(count.max(1)).min(frame_count.max(1));
    if count == 1 {
        return vec![0];
    }
    (0..count).map(|i| (i * last + (count - 1) / 2) / (count - 1)).collect()
}

/// Renders `count` frames of `scene` spread over its flythrough with `trees` and with
/// geometry, each with its forest streamed in full first; saves both PNGs of each frame in
/// `images` when given.
pub fn against_geometry(
    ctx: &GpuContext,
    scene: &Scene,
    lightfields: &(impl crate::lightfield::SpeciesLightFields + ?Sized),
    size: (u32, u32),
    count: u32,
    trees: TreeMode,
    images: Option<&Path>,
) -> std::io::Result<FramesReport> {
    let mut test = Flight::new(ctx, scene, lightfields, size, Some(trees), false);
    let mut reference = Flight::new(ctx, scene, lightfields, size, Some(TreeMode::Geometry), false);
    if let Some(dir) = images {
        std::fs::create_dir_all(dir)?;
    }
    let mut frames = Vec::new();
    for k in spread(scene.frame_count, count) {
        let (a, b) = (test.settled_frame(k), reference.settled_frame(k));
        let (rmse, changed) = frame_rmse(&a, &b);
        if let Some(dir) = images {
            let save = |name: String, img: &image::RgbaImage| {
                crate::app::fly::write_png(&dir.join(name), img).map_err(std::io::Error::other)
            };
            save(format!("frame_{k:05}_{}.png", trees.name()), &a)?;
            save(format!("frame_{k:05}_geometry.png"), &b)?;
        }
        frames.push(FrameError { index: k, sim_time_s: scene.frame_input(k).sim_time_s, rmse, psnr: psnr(rmse), changed });
    }
    let mse = frames.iter().map(|f| f.rmse * f.rmse).sum::<f64>() / frames.len().max(1) as f64;
    Ok(FramesReport { scenario: scene.name.clone(), size: [size.0, size.1], trees: trees.name(), frames, mean_psnr: psnr(mse.sqrt()) })
}

impl FramesReport {
    /// The report as a Markdown table.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        let mut out = format!(
            "# {} at {}x{}: {} against geometry\n\n| frame | time (s) | RMSE | PSNR (dB) | pixels off by > 8 |\n|---:|---:|---:|---:|---:|\n",
            self.scenario, self.size[0], self.size[1], self.trees
        );
        for f in &self.frames {
            let _ = writeln!(out, "| {} | {:.2} | {:.2} | {:.2} | {:.2}% |", f.index, f.sim_time_s, f.rmse, f.psnr, 100.0 * f.changed);
        }
        let _ = writeln!(out, "\nmean PSNR over {} frames: {:.2} dB", self.frames.len(), self.mean_psnr);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_spread_over_the_flight_ends_included() {
        assert_eq!(spread(1200, 10), vec![0, 133, 266, 400, 533, 666, 799, 933, 1066, 1199]);
        assert_eq!(spread(5, 10), vec![0, 1, 2, 3, 4]);
        assert_eq!(spread(100, 1), vec![0]);
        assert_eq!(spread(0, 3), vec![0]);
    }

    #[test]
    fn rmse_counts_every_pixel_and_psnr_follows() {
        let a = image::RgbaImage::from_pixel(4, 4, image::Rgba([10, 20, 30, 255]));
        let mut b = a.clone();
        b.put_pixel(0, 0, image::Rgba([22, 20, 30, 255]));
        let (rmse, changed) = frame_rmse(&a, &b);
        assert!((rmse - (144.0f64 / 48.0).sqrt()).abs() < 1e-12, "{rmse}");
        assert_eq!(changed, 1.0 / 16.0);
        assert_eq!(psnr(0.0), 100.0);
        assert!((psnr(255.0) - 0.0).abs() < 1e-12);
    }
}
