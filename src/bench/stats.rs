//! The statistics of the gate: medians, the coefficient of variation, and a circular block
//! bootstrap of the median of paired changes.
//!
//! Frame times are autocorrelated (neighbouring frames draw nearly the same view, and a burst
//! of load lasts many frames), so resampling single frames would understate the spread. The
//! block bootstrap (Künsch 1989; circular blocks, Politis & Romano 1992) resamples runs of
//! consecutive frames instead, keeping that correlation inside each block.

use rand::{Rng, SeedableRng};

/// The median of `values` (sorted in place; the mean of the middle two for an even count);
/// 0 for none. NaNs sort last.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

/// Standard deviation over mean (the coefficient of variation); 0 for fewer than two values
/// or a zero mean.
pub fn coefficient_of_variation(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    if values.len() < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / n;
    if mean == 0.0 {
        return 0.0;
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    var.sqrt() / mean.abs()
}

/// The robust coefficient of variation: 1.4826 × the median absolute deviation over the
/// median (for normal noise it equals the CV). A few disturbed samples, which inflate the
/// CV, barely move it; 0 for no values or a zero median.
pub fn robust_cv(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    let m = median(&mut v);
    if m == 0.0 {
        return 0.0;
    }
    let mut deviations: Vec<f64> = values.iter().map(|x| (x - m).abs()).collect();
    1.4826 * median(&mut deviations) / m.abs()
}

/// Block length for `n` paired frames: √n, at least 2 (a common choice for the moving-block
/// bootstrap of a median).
pub fn block_length(n: usize) -> usize {
    ((n as f64).sqrt().round() as usize).clamp(2, n.max(2))
}

/// The `confidence` (e.g. 0.95) percentile interval of the median of `values` by a circular
/// block bootstrap with blocks of `block` consecutive values and `resamples` resamples. The
/// generator is seeded with `seed`, so one input always gives one interval. `(0, 0)` for
/// no values.
pub fn bootstrap_median_interval(values: &[f64], block: usize, resamples: usize, confidence: f64, seed: u64) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let block = block.clamp(1, n);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut sample = Vec::with_capacity(n);
    let mut medians = Vec::with_capacity(resamples.max(1));
    for _ in 0..resamples.max(1) {
        sample.clear();
        while sample.len() < n {
            let start = rng.random_range(0..n);
            sample.extend((0..block).map(|i| values[(start + i) % n]).take(n - sample.len()));
        }
        medians.push(median(&mut sample));
    }
    medians.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence.clamp(0.0, 1.0)) / 2.0;
    let at = |q: f64| medians[((q * (medians.len() - 1) as f64).round() as usize).min(medians.len() - 1)];
    (at(tail), at(1.0 - tail))
}

/// ln(Σy / Σx) over paired values, and its `confidence` percentile interval by a circular
/// block bootstrap of the pairs (as [`bootstrap_median_interval`]): the change of a total,
/// for a cost that only some frames pay. `(0, 0, 0)` when either total is 0.
pub fn bootstrap_ratio_of_sums(pairs: &[(f64, f64)], block: usize, resamples: usize, confidence: f64, seed: u64) -> (f64, f64, f64) {
    let ratio = |sample: &mut dyn Iterator<Item = (f64, f64)>| {
        let (x, y) = sample.fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
        if x > 0.0 && y > 0.0 { Some((y / x).ln()) } else { None }
    };
    let n = pairs.len();
    let Some(change) = ratio(&mut pairs.iter().copied()) else {
        return (0.0, 0.0, 0.0);
    };
    let block = block.clamp(1, n);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut changes = Vec::with_capacity(resamples.max(1));
    for _ in 0..resamples.max(1) {
        let mut taken = 0;
        let mut sample = std::iter::from_fn(|| {
            if taken >= n {
                return None;
            }
            let start = rng.random_range(0..n);
            let len = block.min(n - taken);
            taken += len;
            Some((0..len).map(move |i| pairs[(start + i) % n]))
        })
        .flatten();
        changes.extend(ratio(&mut sample));
    }
    if changes.is_empty() {
        return (change, change, change);
    }
    changes.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence.clamp(0.0, 1.0)) / 2.0;
    let at = |q: f64| changes[((q * (changes.len() - 1) as f64).round() as usize).min(changes.len() - 1)];
    (change, at(tail), at(1.0 - tail))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_change_of_a_total_paid_in_some_frames_has_its_known_answer() {
        // Paid every fourth frame: 40 then 50 ms; the totals change by +25 %, and every
        // resample of blocks of four sees the same ratio.
        let pairs: Vec<(f64, f64)> = (0..64).map(|k| if k % 4 == 0 { (40.0, 50.0) } else { (0.0, 0.0) }).collect();
        let (change, lo, hi) = bootstrap_ratio_of_sums(&pairs, 4, 200, 0.95, 7);
        assert!((change - 1.25f64.ln()).abs() < 1e-12 && (lo - change).abs() < 1e-12 && (hi - change).abs() < 1e-12);
        assert_eq!(bootstrap_ratio_of_sums(&[(0.0, 1.0)], 2, 10, 0.95, 1), (0.0, 0.0, 0.0));
        // Noisy pairs: the interval holds the change.
        let noisy: Vec<(f64, f64)> = (0..100).map(|k| (10.0 + (k % 7) as f64, 12.0 + (k % 5) as f64)).collect();
        let (c, lo, hi) = bootstrap_ratio_of_sums(&noisy, 10, 500, 0.95, 3);
        assert!(lo < c && c < hi, "{lo} {c} {hi}");
    }

    #[test]
    fn medians_and_variation_have_known_answers() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut []), 0.0);
        // Mean 5, sample standard deviation sqrt(32/7).
        let v = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert!((coefficient_of_variation(&v) - (32.0f64 / 7.0).sqrt() / 5.0).abs() < 1e-12);
        assert_eq!(coefficient_of_variation(&[1.0]), 0.0);
        // Median 10, absolute deviations 0, 0, 1, 1, 10: MAD 1. One sample twice as slow
        // makes the CV 57 % and the robust CV 15 %.
        let disturbed = [10.0, 10.0, 9.0, 11.0, 20.0];
        assert!((robust_cv(&disturbed) - 0.14826).abs() < 1e-12);
        assert!(coefficient_of_variation(&disturbed) > 0.35);
        assert_eq!(robust_cv(&[]), 0.0);
        assert_eq!(block_length(196), 14);
        assert_eq!(block_length(1), 2);
    }

    #[test]
    fn a_constant_series_has_a_zero_width_interval() {
        let (lo, hi) = bootstrap_median_interval(&[0.25; 50], 7, 500, 0.95, 1);
        assert_eq!((lo, hi), (0.25, 0.25));
        assert_eq!(bootstrap_median_interval(&[], 7, 500, 0.95, 1), (0.0, 0.0));
    }

    #[test]
    fn the_interval_holds_the_true_median_and_narrows_with_more_frames() {
        // A noisy series around 0.1 (a deterministic hash as noise, ±0.05 uniform).
        let noise = |i: usize| ((i.wrapping_mul(2_654_435_761) % 1000) as f64 / 1000.0 - 0.5) * 0.1;
        let short: Vec<f64> = (0..40).map(|i| 0.1 + noise(i)).collect();
        let long: Vec<f64> = (0..400).map(|i| 0.1 + noise(i)).collect();
        let (a, b) = bootstrap_median_interval(&short, block_length(40), 1000, 0.95, 7);
        let (c, d) = bootstrap_median_interval(&long, block_length(400), 1000, 0.95, 7);
        assert!(a < 0.1 && 0.1 < b, "[{a}, {b}]");
        assert!(c < 0.1 && 0.1 < d, "[{c}, {d}]");
        assert!(d - c < b - a, "400 frames give a narrower interval than 40: [{c}, {d}] against [{a}, {b}]");
        // The same seed gives the same interval.
        assert_eq!(bootstrap_median_interval(&short, 6, 1000, 0.95, 7), bootstrap_median_interval(&short, 6, 1000, 0.95, 7));
    }
}
