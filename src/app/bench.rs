//! The bench host (`sylva bench`): renders the flythrough as `fly --no-png` does, drops the
//! warm-up frames, runs the calibration workload between frames, records every pass's work
//! counters, and writes `bench.json`.

use super::fly::{FlyError, Flight};
use crate::bench::calibration::{Calibration, REPEATS};
use crate::bench::{BenchFrame, BenchReport, CalibrationSample, CalibrationSummary, PassCounters, Testbed, FORMAT};
use crate::gpu::GpuContext;
use crate::lightfield::LightFieldBake;
use crate::scenario::TreeMode;
use crate::scene::Scene;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// How to run a bench.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Folder of `bench.json` (created if missing).
    pub out_dir: PathBuf,
    /// Frames rendered from the start of the flythrough, warm-up included.
    pub frames: u64,
    /// Frames rendered first and dropped (lavapipe compiles shaders in the first frames).
    pub warmup: u64,
    /// Image size, overriding the scenario's.
    pub size: Option<(u32, u32)>,
    /// How trees are drawn, overriding the scenario's.
    pub trees: Option<TreeMode>,
    /// Frames between calibration measurements.
    pub calibrate_every: u64,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
}

/// Why a bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The adapter cannot time passes, so there is nothing to normalise.
    #[error("the adapter has no timestamp queries: sylva bench needs them to time passes and its calibration")]
    NoTimestamps,
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] FlyError),
    /// bench.json could not be written.
    #[error(transparent)]
    File(#[from] crate::bench::BenchFileError),
}

/// The calibration sample nearest the middle of frame `k` (ties go to the earlier one).
fn nearest(samples: &[CalibrationSample], k: u64) -> f64 {
    let middle = k as f64 + 0.5;
    samples
        .iter()
        .min_by(|a, b| (a.before_frame as f64 - middle).abs().total_cmp(&(b.before_frame as f64 - middle).abs()))
        .map_or(0.0, |s| s.ms)
}

/// Runs the bench of `scene` and writes `bench.json` into the options' folder.
pub fn bench(ctx: &GpuContext, scene: &Scene, lightfields: &[LightFieldBake], opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let size = opts.size.unwrap_or(scene.render.size);
    let frames = opts.frames.min(scene.frame_count);
    let every = opts.calibrate_every.max(1);
    let mut calibration = Calibration::new(device, queue).ok_or(BenchError::NoTimestamps)?;
    let mut flight = Flight::new(ctx, scene, lightfields, size, opts.trees, true);
    let bar = if opts.progress && frames > 30 { indicatif::ProgressBar::new(frames) } else { indicatif::ProgressBar::hidden() };
    // The first run of the workload compiles its pipeline: not a sample.
    calibration.measure(device, queue);
    let mut samples = Vec::new();
    let mut measured = Vec::new();
    let mut pipeline_statistics = false;
    for k in 0..frames {
        if k % every == 0 {
            samples.push(CalibrationSample { before_frame: k, ms: calibration.measure(device, queue) });
        }
        let frame = flight.frame(k);
        bar.inc(1);
        if k < opts.warmup {
            continue;
        }
        pipeline_statistics |= !frame.counts.is_empty();
        let mut counters: BTreeMap<String, PassCounters> =
            frame.stats.passes.iter().map(|(name, work)| (name.to_string(), PassCounters { work: *work, pipeline: None })).collect();
        for (name, counts) in &frame.counts {
            counters.entry(name.to_string()).or_default().pipeline = Some(*counts);
        }
        let r = frame.record;
        measured.push(BenchFrame {
            index: k,
            sim_time_s: r.sim_time_s,
            calibration_ms: 0.0,
            wall_ms: r.wall_ms,
            cpu_ms: r.cpu_ms,
            passes_ms: r.passes_ms,
            normalised: BTreeMap::new(),
            counters,
            trees_drawn: r.trees_drawn,
            trees_by_mode: frame.stats.trees_by_mode.iter().map(|(m, n)| (m.to_string(), *n)).collect(),
            terrain_triangles: r.terrain_triangles,
        });
    }
    samples.push(CalibrationSample { before_frame: frames, ms: calibration.measure(device, queue) });
    bar.finish_and_clear();
    for f in &mut measured {
        f.calibration_ms = nearest(&samples, f.index);
        let unit = f.calibration_ms.max(1e-9);
        let rows = f.passes_ms.iter().map(|(k, v)| (k.clone(), *v)).chain([("frame".to_owned(), f.wall_ms)]);
        f.normalised = rows.map(|(k, v)| (k, v / unit)).collect();
    }
    // The calibration's steadiness over the measured part of the run.
    let mut steady: Vec<f64> = samples.iter().filter(|s| s.before_frame >= opts.warmup).map(|s| s.ms).collect();
    let cv = crate::bench::stats::coefficient_of_variation(&steady);
    let robust_cv = crate::bench::stats::robust_cv(&steady);
    let median_ms = crate::bench::stats::median(&mut steady);
    let report = BenchReport {
        format: FORMAT,
        testbed: Testbed::here(&ctx.info, size, flight.trees_mode_name()),
        scenario: scene.name.clone(),
        frames_rendered: frames,
        warmup: opts.warmup,
        pipeline_statistics,
        texture_bytes: flight.renderer().texture_bytes(),
        calibration: CalibrationSummary { every_frames: every, repeats: REPEATS, median_ms, cv, robust_cv, samples },
        frames: measured,
    };
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| FlyError::Write { path: opts.out_dir.clone(), source })?;
    report.save(&opts.out_dir.join("bench.json"))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_frame_takes_the_nearest_calibration() {
        let s = |before_frame, ms| CalibrationSample { before_frame, ms };
        let samples = [s(0, 1.0), s(4, 2.0), s(8, 3.0)];
        assert_eq!(nearest(&samples, 0), 1.0);
        assert_eq!(nearest(&samples, 1), 1.0);
        // Frame 2 spans [2, 3): its middle 2.5 is nearer 4 than 0.
        assert_eq!(nearest(&samples, 2), 2.0);
        assert_eq!(nearest(&samples, 5), 2.0);
        assert_eq!(nearest(&samples, 7), 3.0);
        assert_eq!(nearest(&[], 7), 0.0);
    }
}
