//! Issue 11's acceptance figures for the hand-over from impostors to the canopy layer, from
//! `handover`'s rings and pictures: the radial profile against a smooth fit through the rings
//! outside the transition band, the step across the band, and range invariance (the same view
//! with impostors to R and to 2.5 R, compared block by block between R and 2.5 R).

use super::color::{delta_e_2000, lab_from_linear_srgb};
use super::handover::Ring;
use crate::lighting::luminance;
use glam::{DMat3, DVec3, Vec3};

/// Where the transition band lies, as a share of the impostor range R: impostors fade out and
/// the canopy fades in over its last fifth.
pub const BAND: (f64, f64) = (crate::render::FOREST_FADE_FROM, 1.0);

/// One ring inside the band against the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandRing {
    /// Where the ring starts, metres from the eye.
    pub from_m: f64,
    /// The ring's mean luminance over the fit's.
    pub luminance_ratio: f64,
    /// ΔE₀₀ between the ring's mean colour and the fit's, both as displayed.
    pub delta_e: f64,
}

/// The radial profile's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileCheck {
    /// The rings inside the band, nearest first.
    pub band: Vec<BandRing>,
    /// Root mean square of the luminance residuals (ring over fit, less 1) of the rings the
    /// fit passes through: how smooth the profile is outside the band.
    pub fit_rms: f64,
    /// With the fit divided out, the first ring beyond the band (canopy alone) less the last
    /// ring before it (impostors alone), in luminance: the step the band smooths over.
    pub step: f64,
}

/// A quadratic in the view's zenith cosine, which for flat ground goes as 1/distance: the
/// far field's reflectance is a smooth function of the view direction, so a low-order fit in
/// R/d follows it where one in d would need more terms.
fn basis(d_m: f64, reach_m: f64) -> DVec3 {
    let u = reach_m / d_m;
    DVec3::new(1.0, u, u * u)
}

/// Weighted least squares of `value` over `rings` (each `width` wide) in `basis` (weights:
/// the rings' pixels).
fn fit(rings: &[&Ring], width: f64, reach_m: f64, value: impl Fn(&Ring) -> f64) -> DVec3 {
    let (mut normal, mut rhs) = (DMat3::ZERO, DVec3::ZERO);
    for r in rings {
        let b = basis(r.from_m + 0.5 * width, reach_m);
        let w = r.pixels as f64;
        normal += DMat3::from_cols(b * b.x, b * b.y, b * b.z) * w;
        rhs += b * (w * value(r));
    }
    normal.inverse() * rhs
}

fn ring_width(rings: &[&Ring]) -> f64 {
    rings.windows(2).map(|w| w[1].from_m - w[0].from_m).fold(f64::MAX, f64::min)
}

/// The radial profile over `rings` (from `handover::measure`, narrow rings from 0.5 R
/// to 3 R) for impostors to `reach_m`, as displayed under the tone map's `exposure`: a
/// quadratic fit in R/d of each channel through the rings outside the band that hold at least
/// `min_pixels`, and each ring inside the band against it.
pub fn radial_profile(rings: &[Ring], reach_m: f64, exposure: f64, min_pixels: usize) -> ProfileCheck {
    let in_band = |r: &Ring| r.from_m >= BAND.0 * reach_m && r.from_m < BAND.1 * reach_m;
    let used: Vec<&Ring> = rings.iter().filter(|r| r.pixels >= min_pixels && r.from_m >= 0.5 * reach_m && r.from_m < 3.0 * reach_m).collect();
    let outside: Vec<&Ring> = used.iter().copied().filter(|r| !in_band(r)).collect();
    let width = ring_width(&used);
    let coefficients: Vec<DVec3> = (0..3).map(|c| fit(&outside, width, reach_m, |r| r.scene_rgb[c])).collect();
    let fitted = |r: &Ring| {
        let b = basis(r.from_m + 0.5 * width, reach_m);
        [coefficients[0].dot(b), coefficients[1].dot(b), coefficients[2].dot(b)]
    };
    let seen = |rgb: [f64; 3]| lab_from_linear_srgb(displayed(rgb, exposure));
    let residual = |r: &Ring| luminance(r.scene_rgb) / luminance(fitted(r)) - 1.0;
    let band = used
        .iter()
        .filter(|r| in_band(r))
        .map(|r| BandRing { from_m: r.from_m, luminance_ratio: 1.0 + residual(r), delta_e: delta_e_2000(seen(r.scene_rgb), seen(fitted(r))) })
        .collect();
    let fit_rms = (outside.iter().map(|r| residual(r).powi(2)).sum::<f64>() / outside.len().max(1) as f64).sqrt();
    let before = outside.iter().rev().find(|r| r.from_m < BAND.0 * reach_m);
    let after = outside.iter().find(|r| r.from_m >= BAND.1 * reach_m);
    let step = match (before, after) {
        (Some(b), Some(a)) => residual(a) - residual(b),
        _ => f64::NAN,
    };
    ProfileCheck { band, fit_rms, step }
}

/// `radiance` as displayed, linear in [0, 1), under the tone map's `exposure`
/// (`lighting::tonemap`).
pub fn displayed(radiance: [f64; 3], exposure: f64) -> [f64; 3] {
    crate::lighting::tonemap(Vec3::from_array(radiance.map(|v| v as f32)), exposure as f32).to_array().map(f64::from)
}

/// One 32 × 32 block of the range-invariance comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    /// The block's top left pixel.
    pub x: u32,
    /// Its row.
    pub y: u32,
    /// Pixels compared (those whose ground lies between R and 2.5 R).
    pub pixels: usize,
    /// Mean ΔE₀₀ between the two blurred pictures over those pixels.
    pub delta_e: f64,
    /// ΔE₀₀ between the two pictures' mean colours over those pixels.
    pub delta_e_of_means: f64,
    /// Mean luminance of the picture with the longer range over that with the shorter.
    pub luminance_ratio: f64,
}

/// A block's side, pixels.
pub const BLOCK: u32 = 32;

/// Box blur of `display` (displayed linear colours, `size`) over (2·`radius` + 1)² pixels,
/// the window clipped at the picture's edges.
pub fn box_blur(display: &[[f64; 3]], size: (u32, u32), radius: u32) -> Vec<[f64; 3]> {
    let (w, h) = (size.0 as i64, size.1 as i64);
    let r = i64::from(radius);
    let pass = |src: &[[f64; 3]], dx: i64, dy: i64| -> Vec<[f64; 3]> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                let (mut sum, mut n) = ([0.0; 3], 0.0);
                for k in -r..=r {
                    let (sx, sy) = (x + k * dx, y + k * dy);
                    if sx >= 0 && sx < w && sy >= 0 && sy < h {
                        let p = src[(sy * w + sx) as usize];
                        (0..3).for_each(|c| sum[c] += p[c]);
                        n += 1.0;
                    }
                }
                sum.map(|s| s / n)
            })
            .collect()
    };
    pass(&pass(display, 1, 0), 0, 1)
}

/// Compares two displayed pictures (`near`: impostors to R, `far`: to 2.5 R, both blurred
/// over the tree spacing) in 32 × 32 blocks over the pixels `compared` marks; a block counts
/// when at least half its pixels are compared.
pub fn compare_blocks(near: &[[f64; 3]], far: &[[f64; 3]], compared: &[bool], size: (u32, u32)) -> Vec<Block> {
    let mut blocks = Vec::new();
    for by in (0..size.1).step_by(BLOCK as usize) {
        for bx in (0..size.0).step_by(BLOCK as usize) {
            let (mut n, mut de, mut sum_near, mut sum_far) = (0usize, 0.0, [0.0; 3], [0.0; 3]);
            for y in by..(by + BLOCK).min(size.1) {
                for x in bx..(bx + BLOCK).min(size.0) {
                    let i = (y * size.0 + x) as usize;
                    if compared[i] {
                        n += 1;
                        de += delta_e_2000(lab_from_linear_srgb(near[i]), lab_from_linear_srgb(far[i]));
                        (0..3).for_each(|c| {
                            sum_near[c] += near[i][c];
                            sum_far[c] += far[i][c];
                        });
                    }
                }
            }
            if 2 * n as u32 >= BLOCK * BLOCK {
                let (mean_near, mean_far) = (sum_near.map(|v| v / n as f64), sum_far.map(|v| v / n as f64));
                blocks.push(Block {
                    x: bx,
                    y: by,
                    pixels: n,
                    delta_e: de / n as f64,
                    delta_e_of_means: delta_e_2000(lab_from_linear_srgb(mean_near), lab_from_linear_srgb(mean_far)),
                    luminance_ratio: luminance(mean_far) / luminance(mean_near),
                });
            }
        }
    }
    blocks
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(from_m: f64, lum: f64) -> Ring {
        Ring { from_m, pixels: 500, scene: lum, canopy: lum, scene_rgb: [lum; 3], canopy_rgb: [lum; 3], ..Default::default() }
    }

    #[test]
    fn a_profile_smooth_in_the_view_cosine_fits_exactly_and_a_step_is_measured() {
        let reach = 1_000.0;
        let smooth = |d: f64| 0.01 + 0.004 * (reach / d) - 0.001 * (reach / d).powi(2);
        let rings: Vec<Ring> = (20..120).map(|k| ring(25.0 * k as f64, smooth(25.0 * k as f64 + 12.5))).collect();
        let check = radial_profile(&rings, reach, 10.0, 1);
        assert_eq!(check.band.len(), 8);
        assert!(check.fit_rms < 1e-9 && check.step.abs() < 1e-9, "{check:?}");
        assert!(check.band.iter().all(|b| (b.luminance_ratio - 1.0).abs() < 1e-9 && b.delta_e < 1e-6), "{check:?}");
        // The impostors 4 % dark: the step shows, less what the quadratic's bend absorbs of
        // it (measured: 3.05 % of the true 4.17 %), and the band's rings lie off the fit.
        let stepped: Vec<Ring> = rings.iter().map(|r| if r.from_m < reach { ring(r.from_m, r.scene * 0.96) } else { *r }).collect();
        let check = radial_profile(&stepped, reach, 10.0, 1);
        let true_step = 0.04 / 0.96;
        assert!(check.step > 0.6 * true_step && check.step <= true_step, "{check:?}");
        assert!(check.band.iter().any(|b| b.luminance_ratio < 0.985), "{check:?}");
    }

    #[test]
    fn blocks_compare_only_the_marked_pixels_and_blurring_keeps_a_uniform_picture() {
        let size = (64, 64);
        let grey = vec![[0.2; 3]; 64 * 64];
        assert!(box_blur(&grey, size, 2).iter().all(|p| p.iter().all(|v| (v - 0.2).abs() < 1e-12)));
        // A checkerboard blurs towards its mean.
        let board: Vec<[f64; 3]> = (0..64 * 64).map(|i| if (i % 64 + i / 64) % 2 == 0 { [0.1; 3] } else { [0.3; 3] }).collect();
        let blurred = box_blur(&board, size, 1);
        assert!((blurred[65][0] - 0.2).abs() < 0.03);
        let lighter: Vec<[f64; 3]> = grey.iter().map(|p| p.map(|v| v * 1.1)).collect();
        // The top half is compared: two blocks of the four.
        let compared: Vec<bool> = (0..64 * 64).map(|i| i / 64 < 32).collect();
        let blocks = compare_blocks(&grey, &lighter, &compared, size);
        assert_eq!(blocks.len(), 2);
        let expected = delta_e_2000(lab_from_linear_srgb([0.2; 3]), lab_from_linear_srgb([0.22; 3]));
        assert!(blocks.iter().all(|b| (b.delta_e - expected).abs() < 1e-9 && (b.delta_e_of_means - expected).abs() < 1e-9 && (b.luminance_ratio - 1.1).abs() < 1e-9 && b.pixels == 1024));
    }
}
