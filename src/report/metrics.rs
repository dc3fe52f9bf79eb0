//! Reconstruction error of an impostor render against the geometry render of the same view.

use super::bench::Capture;
use serde::Serialize;

/// How far a render is from the reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Root mean square colour difference over pixels either image covers, in 8-bit levels
    /// (a pixel only one covers counts against transparent black).
    pub rmse: f64,
    /// Peak signal-to-noise ratio, dB: 20·log10(255 / rmse) (100 for identical images).
    pub psnr: f64,
    /// Silhouette intersection over union.
    pub iou: f64,
    /// Mean absolute depth difference over pixels both cover, in bounding radii of the tree.
    pub depth_err: f64,
}

/// Compares `test` with `reference`; `radius_m` converts depth to bounding radii.
pub fn compare(reference: &Capture, test: &Capture, radius_m: f64) -> Metrics {
    let (mut sq, mut union, mut both, mut depth) = (0.0f64, 0usize, 0usize, 0.0f64);
    for (k, (a, b)) in reference.image.pixels().zip(test.image.pixels()).enumerate() {
        let (ca, cb) = (a[3] > 0, b[3] > 0);
        if !(ca || cb) {
            continue;
        }
        union += 1;
        for c in 0..3 {
            let va = if ca { f64::from(a[c]) } else { 0.0 };
            let vb = if cb { f64::from(b[c]) } else { 0.0 };
            sq += (va - vb).powi(2);
        }
        if ca && cb {
            both += 1;
            depth += f64::from((reference.depth_m[k] - test.depth_m[k]).abs());
        }
    }
    let rmse = if union > 0 { (sq / (3 * union) as f64).sqrt() } else { 0.0 };
    Metrics {
        rmse,
        psnr: if rmse > 0.0 { 20.0 * (255.0 / rmse).log10() } else { 100.0 },
        iou: if union > 0 { both as f64 / union as f64 } else { 1.0 },
        depth_err: if both > 0 { depth / both as f64 / radius_m } else { 0.0 },
    }
}

/// Mean of metrics (PSNR recomputed from the mean RMSE).
pub fn mean(all: &[Metrics]) -> Metrics {
    let n = all.len().max(1) as f64;
    let rmse = all.iter().map(|m| m.rmse).sum::<f64>() / n;
    Metrics {
        rmse,
        psnr: if rmse > 0.0 { 20.0 * (255.0 / rmse).log10() } else { 100.0 },
        iou: all.iter().map(|m| m.iou).sum::<f64>() / n,
        depth_err: all.iter().map(|m| m.depth_err).sum::<f64>() / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn capture(pixels: &[[u8; 4]], depth: &[f32]) -> Capture {
        let raw: Vec<u8> = pixels.iter().flatten().copied().collect();
        Capture { image: image::RgbaImage::from_raw(pixels.len() as u32, 1, raw).unwrap(), depth_m: depth.to_vec(), ms: 0.0 }
    }

    #[test]
    fn identical_renders_have_no_error() {
        let a = capture(&[[10, 20, 30, 255], [0, 0, 0, 0]], &[5.0, 0.0]);
        let m = compare(&a, &a, 1.0);
        assert_eq!((m.rmse, m.psnr, m.iou, m.depth_err), (0.0, 100.0, 1.0, 0.0));
    }

    #[test]
    fn known_differences_give_known_numbers() {
        // Pixel 0: both cover, colours differ by 3 in every channel, depths by 0.5 m.
        // Pixel 1: only the test covers (white against transparent black).
        let a = capture(&[[10, 10, 10, 255], [0, 0, 0, 0], [0, 0, 0, 0]], &[4.0, 0.0, 0.0]);
        let b = capture(&[[13, 13, 13, 255], [255, 255, 255, 255], [0, 0, 0, 0]], &[4.5, 3.0, 0.0]);
        let m = compare(&a, &b, 2.0);
        let want_rmse = ((3.0 * 9.0 + 3.0 * 255.0f64.powi(2)) / 6.0).sqrt();
        assert!((m.rmse - want_rmse).abs() < 1e-9);
        assert!((m.iou - 0.5).abs() < 1e-12);
        assert!((m.depth_err - 0.25).abs() < 1e-9);
        assert!((m.psnr - 20.0 * (255.0 / want_rmse).log10()).abs() < 1e-9);
    }
}
