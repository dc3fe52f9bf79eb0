//! The bench host (`sylva bench`): renders the flythrough as `fly --no-png` does, drops the
//! warm-up frames, runs the calibration workload between frames, records every pass's work
//! counters, and writes `bench.json`. With several runs, each frame keeps its fastest.

use super::fly::{FlyError, Flight};
use crate::bench::calibration::{Calibration, REPEATS};
use crate::bench::{BenchFrame, BenchReport, CalibrationSample, CalibrationSummary, PassCounters, Testbed, FORMAT};
use crate::gpu::GpuContext;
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
    /// Runs of the whole flythrough, each from a fresh renderer (at least 1). Each frame keeps
    /// the run in which it was fastest (normalised frame time): a stall of the host hits one
    /// run's frame, work that sylva does every time (streaming, shadow refreshes, the valley's
    /// trees) hits every run's.
    pub runs: u32,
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

/// One run of the flythrough: its measured frames, normalised by the nearest calibration,
/// and the calibration's samples.
struct Run {
    frames: Vec<BenchFrame>,
    samples: Vec<CalibrationSample>,
    pipeline_statistics: bool,
    texture_bytes: u64,
    trees_mode: &'static str,
}

/// Renders `frames` frames of `scene` from a fresh renderer, the calibration every `every`
/// frames, and keeps those after the warm-up.
fn run_once(ctx: &GpuContext, scene: &Scene, lightfields: &(impl crate::lightfield::SpeciesLightFields + ?Sized), opts: &BenchOptions, calibration: &mut Calibration, bar: &indicatif::ProgressBar) -> Run {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let size = opts.size.unwrap_or(scene.render.size);
    let frames = opts.frames.min(scene.frame_count);
    let every = opts.calibrate_every.max(1);
    let mut flight = Flight::new(ctx, scene, lightfields, size, opts.trees, true);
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
    for f in &mut measured {
        f.calibration_ms = nearest(&samples, f.index);
        let unit = f.calibration_ms.max(1e-9);
        let rows = f.passes_ms.iter().map(|(k, v)| (k.clone(), *v)).chain([("frame".to_owned(), f.wall_ms)]);
        f.normalised = rows.map(|(k, v)| (k, v / unit)).collect();
    }
    Run { frames: measured, samples, pipeline_statistics, texture_bytes: flight.renderer().texture_bytes(), trees_mode: flight.trees_mode_name() }
}

/// Frame by frame, the run whose normalised frame time is least, whole (its passes, its
/// calibration); and the frames whose work counters differ between runs, which a deterministic
/// flythrough never gives. `runs` holds at least one run, each of the same frames.
fn fastest_per_frame(runs: Vec<Vec<BenchFrame>>) -> (Vec<BenchFrame>, Vec<u64>) {
    let mut runs = runs.into_iter();
    let mut fastest = runs.next().unwrap_or_default();
    let mut differing = std::collections::BTreeSet::new();
    for run in runs {
        for (best, f) in fastest.iter_mut().zip(run) {
            debug_assert_eq!(best.index, f.index);
            let same_work = (&best.counters, &best.trees_by_mode, best.trees_drawn, best.terrain_triangles) == (&f.counters, &f.trees_by_mode, f.trees_drawn, f.terrain_triangles);
            if !same_work {
                differing.insert(f.index);
            }
            if f.normalised["frame"] < best.normalised["frame"] {
                *best = f;
            }
        }
    }
    (fastest, differing.into_iter().collect())
}

/// Runs the bench of `scene` and writes `bench.json` into the options' folder.
pub fn bench(ctx: &GpuContext, scene: &Scene, lightfields: &(impl crate::lightfield::SpeciesLightFields + ?Sized), opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let size = opts.size.unwrap_or(scene.render.size);
    let frames = opts.frames.min(scene.frame_count);
    let runs = opts.runs.max(1);
    let mut calibration = Calibration::new(device, queue).ok_or(BenchError::NoTimestamps)?;
    let bar = if opts.progress && frames * u64::from(runs) > 30 { indicatif::ProgressBar::new(frames * u64::from(runs)) } else { indicatif::ProgressBar::hidden() };
    // The first run of the workload compiles its pipeline: not a sample.
    calibration.measure(device, queue);
    let done: Vec<Run> = (0..runs).map(|_| run_once(ctx, scene, lightfields, opts, &mut calibration, &bar)).collect();
    bar.finish_and_clear();
    // The calibration's steadiness over the measured part of every run.
    let mut steady: Vec<f64> = done.iter().flat_map(|r| &r.samples).filter(|s| s.before_frame >= opts.warmup).map(|s| s.ms).collect();
    let cv = crate::bench::stats::coefficient_of_variation(&steady);
    let robust_cv = crate::bench::stats::robust_cv(&steady);
    let median_ms = crate::bench::stats::median(&mut steady);
    let first = &done[0];
    let (pipeline_statistics, texture_bytes, trees_mode) = (first.pipeline_statistics, first.texture_bytes, first.trees_mode);
    let samples: Vec<CalibrationSample> = done.iter().flat_map(|r| r.samples.iter().copied()).collect();
    let (measured, differing) = fastest_per_frame(done.into_iter().map(|r| r.frames).collect());
    if !differing.is_empty() {
        tracing::warn!("the work counters differ between runs in {} frames (first: frame {}): the flythrough did not repeat its work", differing.len(), differing[0]);
    }
    let report = BenchReport {
        format: FORMAT,
        testbed: Testbed::here(&ctx.info, size, trees_mode),
        scenario: scene.name.clone(),
        frames_rendered: frames,
        warmup: opts.warmup,
        runs,
        pipeline_statistics,
        texture_bytes,
        calibration: CalibrationSummary { every_frames: opts.calibrate_every.max(1), repeats: REPEATS, median_ms, cv, robust_cv, samples },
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

    fn frame(index: u64, cu: f64, trees: u64) -> BenchFrame {
        BenchFrame {
            index,
            sim_time_s: index as f64 / 60.0,
            calibration_ms: 10.0,
            wall_ms: 10.0 * cu,
            cpu_ms: 1.0,
            passes_ms: BTreeMap::from([("forest".to_owned(), 5.0 * cu)]),
            normalised: BTreeMap::from([("forest".to_owned(), 0.5 * cu), ("frame".to_owned(), cu)]),
            counters: BTreeMap::new(),
            trees_drawn: trees,
            trees_by_mode: BTreeMap::new(),
            terrain_triangles: 100,
        }
    }

    #[test]
    fn each_frame_keeps_its_fastest_run_whole() {
        // Run 1 stalls in frame 11, run 0 in frame 12; frame 10 ties (the first run stays).
        let runs = vec![vec![frame(10, 2.0, 5), frame(11, 2.1, 5), frame(12, 3.5, 5)], vec![frame(10, 2.0, 5), frame(11, 4.0, 5), frame(12, 2.2, 5)]];
        let (fastest, differing) = fastest_per_frame(runs);
        let cu: Vec<f64> = fastest.iter().map(|f| f.normalised["frame"]).collect();
        assert_eq!(cu, [2.0, 2.1, 2.2]);
        // Whole: the pass times come from the same run as the frame's.
        assert_eq!(fastest[2].normalised["forest"], 1.1);
        assert_eq!(fastest[2].wall_ms, 22.0);
        assert!(differing.is_empty(), "{differing:?}");
    }

    #[test]
    fn frames_whose_work_differs_between_runs_are_named() {
        let runs = vec![vec![frame(10, 2.0, 5), frame(11, 2.0, 5)], vec![frame(10, 2.0, 5), frame(11, 2.0, 6)], vec![frame(10, 2.0, 5), frame(11, 1.0, 5)]];
        let (fastest, differing) = fastest_per_frame(runs);
        assert_eq!(differing, [11]);
        assert_eq!(fastest.len(), 2);
        // One run alone: itself.
        let (one, none) = fastest_per_frame(vec![vec![frame(10, 2.5, 5)]]);
        assert_eq!((one[0].normalised["frame"], none.len()), (2.5, 0));
    }
}
