//! A bench run against a baseline: per pass and for the whole frame, the median of the paired
//! frames' changes in calibration units, its block-bootstrap interval and a verdict; and every
//! work counter, compared exactly.
//!
//! The rules (README, "Guarding the frame budget"):
//! - Counters are deterministic. A counter whose total over the paired frames changes by more
//!   than [`COUNTER_TOLERANCE`] is reported with its pass, and more work is a regression on its
//!   own, with no timing noise at all.
//! - Times: frame k of the new run is paired with frame k of the baseline (the flythrough is
//!   deterministic). A row is slower only when the median change exceeds the threshold *and*
//!   the bootstrap interval lies wholly above zero; faster symmetrically (in log ratio). A
//!   median beyond the threshold whose interval reaches zero, or a calibration too noisy to
//!   trust, is "inconclusive". So is a calibration that moved between the runs by more than
//!   [`CompareOptions::max_calibration_shift`]: a machine whose load changed does not slow
//!   the calibration and the passes alike. Two busy threads on two cores slowed the
//!   calibration more (1.95× against the passes' 1.6–1.9×); a host busy with other guests
//!   slowed it less (a calibration +13.9 % with every pass of an unchanged build +13 to +31 %
//!   in calibration units, its counters identical). Past the shift, the gate does not guess.
//! - Another machine (adapter, driver, CPU, cores, `LP_NUM_THREADS`) makes the time verdicts
//!   advisory; another adapter or driver makes the counters advisory too. Another size or tree
//!   mode is a change of workload: it is named, and judged like any other change.

use super::{raw_ms, stats, BenchReport, Testbed};
use serde::Serialize;
use std::collections::BTreeMap;

/// Exit code of `sylva bench compare` for a regression.
pub const REGRESSION_EXIT: u8 = 4;
/// Exit code for an inconclusive comparison (no regression found, but a time could not be judged).
pub const INCONCLUSIVE_EXIT: u8 = 5;
/// Relative change of a counter's total that is reported (and decides).
pub const COUNTER_TOLERANCE: f64 = 0.01;
/// Fewest paired frames a time verdict is given on.
pub const MIN_PAIRED_FRAMES: usize = 10;
/// A pass that only some frames run is judged by its mean per frame, which a handful of
/// frames carry, so a stall in one of them moves it far: its change is judged only when it
/// moves the frame's mean by at least this share. It is the frame's own run-to-run noise (the
/// largest A/A change measured on the CI segment was 2.3 %).
pub const AMORTISED_FRAME_FLOOR: f64 = 0.025;

/// How to judge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CompareOptions {
    /// Relative slowdown that counts as a regression (0.15: 15 %).
    pub threshold: f64,
    /// Largest robust coefficient of variation of the calibration (either run) at which times
    /// are judged.
    pub max_calibration_cv: f64,
    /// Largest change of the calibration's median between the runs at which times are judged
    /// (0.10: the new run's calibration within 1/1.1 and 1.1 times the baseline's; the same
    /// machine, quiet, measured 12.2–13.3 ms over a day against the baseline's 12.35).
    pub max_calibration_shift: f64,
    /// Confidence of the bootstrap interval.
    pub confidence: f64,
    /// Bootstrap resamples.
    pub resamples: usize,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions { threshold: 0.15, max_calibration_cv: 0.05, max_calibration_shift: 0.10, confidence: 0.95, resamples: 2000 }
    }
}

/// A row's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Within the threshold.
    Same,
    /// Faster (or less work) beyond the threshold.
    Faster,
    /// Slower (or more work) beyond the threshold.
    Slower,
    /// Cannot be decided from these runs.
    Inconclusive,
}

impl Verdict {
    /// The verdict as the table prints it.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Same => "same",
            Verdict::Faster => "faster",
            Verdict::Slower => "slower",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// One pass's (or the frame's, or the CPU's) times, base against new.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeRow {
    /// Pass name, or "frame" (the wall time).
    pub name: String,
    /// Frames paired for it.
    pub frames: usize,
    /// Whether the pass runs in only some frames (a cache refreshed now and then): then the
    /// figures below are means per frame, a frame without the pass counting 0, and the change
    /// is that of the total over the paired frames.
    pub amortised: bool,
    /// Median over those frames (mean when amortised), calibration units.
    pub base_cu: f64,
    /// Median over those frames (mean when amortised), calibration units.
    pub new_cu: f64,
    /// Median over those frames (mean when amortised), ms (for reading; not judged).
    pub base_ms: f64,
    /// Median over those frames (mean when amortised), ms.
    pub new_ms: f64,
    /// Median of the paired changes new/base − 1 (when amortised, of the totals).
    pub change: f64,
    /// Its bootstrap interval.
    pub interval: [f64; 2],
    /// The verdict.
    pub verdict: Verdict,
    /// Why, when it is not "same".
    pub why: String,
}

/// A counter whose total changed beyond the tolerance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CounterChange {
    /// Pass ("frame" for the frame's own counters).
    pub pass: String,
    /// Counter.
    pub counter: String,
    /// Total over the paired frames in the baseline.
    pub base: u64,
    /// Total over the paired frames in the new run.
    pub new: u64,
    /// new/base − 1; `None` when the baseline had none.
    pub change: Option<f64>,
    /// Slower (more work) or faster (less).
    pub verdict: Verdict,
}

/// The two runs' calibrations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationCheck {
    /// Median calibration time, ms.
    pub base_median_ms: f64,
    /// Median calibration time, ms.
    pub new_median_ms: f64,
    /// Robust coefficient of variation (the one judged).
    pub base_cv: f64,
    /// Robust coefficient of variation (the one judged).
    pub new_cv: f64,
    /// Plain coefficient of variation, for reading.
    pub base_plain_cv: f64,
    /// Plain coefficient of variation, for reading.
    pub new_plain_cv: f64,
    /// The limit either may reach.
    pub max_cv: f64,
    /// new median / base median − 1.
    pub shift: f64,
    /// The limit of its size (in log ratio, so that 1.25× and 1/1.25× are alike).
    pub max_shift: f64,
    /// Whether a CV or the shift exceeds its limit (then no time is judged).
    pub too_noisy: bool,
}

/// The comparison's result, and its exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// No regression.
    Pass,
    /// A decisive row is slower, or a decisive counter shows more work.
    Regression,
    /// No regression found, but a decisive time could not be judged.
    Inconclusive,
}

impl Outcome {
    /// 0, [`REGRESSION_EXIT`] or [`INCONCLUSIVE_EXIT`].
    pub fn exit_code(self) -> u8 {
        match self {
            Outcome::Pass => 0,
            Outcome::Regression => REGRESSION_EXIT,
            Outcome::Inconclusive => INCONCLUSIVE_EXIT,
        }
    }
}

/// The whole comparison, as `compare.json` holds it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The new run's scenario.
    pub new_scenario: String,
    /// The baseline's scenario.
    pub base_scenario: String,
    /// The new run's testbed.
    pub new_testbed: Testbed,
    /// The baseline's testbed.
    pub base_testbed: Testbed,
    /// Where the testbeds differ (empty: the same).
    pub testbed_differences: Vec<String>,
    /// Runs of the flythrough each report's frames are the fastest of: new, base.
    pub runs: (u32, u32),
    /// Whether the time verdicts are advisory (another machine).
    pub times_advisory: bool,
    /// Whether the counter verdicts are advisory (another adapter or driver).
    pub counters_advisory: bool,
    /// How it was judged.
    pub options: CompareOptions,
    /// Frames present in both runs.
    pub paired_frames: usize,
    /// The calibrations.
    pub calibration: CalibrationCheck,
    /// Time rows: passes in recording order, then "frame".
    pub rows: Vec<TimeRow>,
    /// Counters compared (pass × counter).
    pub counters_compared: usize,
    /// Whether every counter was equal in every paired frame.
    pub counters_identical: bool,
    /// Counters whose totals changed beyond the tolerance.
    pub counter_changes: Vec<CounterChange>,
    /// What regressed, one line each (decisive rows and counters only).
    pub regressions: Vec<String>,
    /// The result.
    pub outcome: Outcome,
}

/// Sort key of a row name: the passes in recording order, unknown passes after, then "frame".
pub fn row_order(name: &str) -> (usize, String) {
    let known = ["shadow", "shadow_far", "terrain", "terrain_shade", "forest", "forest_light", "sky"];
    let rank = match name {
        "frame" => 100,
        n => known.iter().position(|k| *k == n).unwrap_or(50),
    };
    (rank, name.to_owned())
}

/// A fixed seed per row, so that one pair of files always gives one interval.
fn seed(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// `x` as a signed percentage with one decimal, e.g. "+12.5%".
pub(super) fn signed_percent(x: f64) -> String {
    format!("{:+.1}%", 100.0 * x)
}

/// Compares `new` against `base`. Fails (bad input) when the runs share no frame.
pub fn compare(new: &BenchReport, base: &BenchReport, opts: &CompareOptions) -> Result<Comparison, String> {
    let base_by_index: BTreeMap<u64, &super::BenchFrame> = base.frames.iter().map(|f| (f.index, f)).collect();
    let pairs: Vec<_> = new.frames.iter().filter_map(|n| base_by_index.get(&n.index).map(|b| (*b, n))).collect();
    if new.frames.is_empty() || base.frames.is_empty() {
        return Err("a run holds no measured frames".into());
    }
    if pairs.is_empty() {
        return Err(format!(
            "the runs share no frame: the new run measured frames {}..{}, the baseline {}..{}",
            new.frames[0].index,
            new.frames[new.frames.len() - 1].index,
            base.frames[0].index,
            base.frames[base.frames.len() - 1].index
        ));
    }
    let testbed_differences = base.testbed.differences(&new.testbed);
    let times_advisory = !base.testbed.machine_differences(&new.testbed).is_empty();
    let counters_advisory = !base.testbed.same_adapter(&new.testbed);
    let shift = new.calibration.median_ms / base.calibration.median_ms.max(1e-9) - 1.0;
    let shifted = shift.ln_1p().abs() > opts.max_calibration_shift.ln_1p() || !shift.is_finite();
    let calibration = CalibrationCheck {
        base_median_ms: base.calibration.median_ms,
        new_median_ms: new.calibration.median_ms,
        base_cv: base.calibration.robust_cv,
        new_cv: new.calibration.robust_cv,
        base_plain_cv: base.calibration.cv,
        new_plain_cv: new.calibration.cv,
        max_cv: opts.max_calibration_cv,
        shift,
        max_shift: opts.max_calibration_shift,
        too_noisy: base.calibration.robust_cv > opts.max_calibration_cv || new.calibration.robust_cv > opts.max_calibration_cv || shifted,
    };

    let mut names: Vec<String> = pairs.iter().flat_map(|(b, n)| b.normalised.keys().chain(n.normalised.keys()).cloned()).collect();
    names.sort_by_key(|n| row_order(n));
    names.dedup();
    let rows: Vec<TimeRow> = names.iter().map(|name| time_row(name, &pairs, &calibration, opts)).collect();

    // Counters: totals over the paired frames, and whether every frame matched exactly.
    let mut totals: BTreeMap<(String, String), (u64, u64)> = BTreeMap::new();
    let mut identical = true;
    for (b, n) in &pairs {
        let (bv, nv) = (base.counter_values(b), new.counter_values(n));
        identical &= bv == nv;
        for (pass, counter, v) in bv {
            totals.entry((pass, counter)).or_default().0 += v;
        }
        for (pass, counter, v) in nv {
            totals.entry((pass, counter)).or_default().1 += v;
        }
    }
    let counter_changes: Vec<CounterChange> = totals
        .iter()
        .filter_map(|((pass, counter), &(b, n))| {
            let change = (b > 0).then(|| n as f64 / b as f64 - 1.0);
            let beyond = match change {
                Some(c) => c.abs() > COUNTER_TOLERANCE,
                None => n > 0,
            };
            beyond.then(|| CounterChange {
                pass: pass.clone(),
                counter: counter.clone(),
                base: b,
                new: n,
                change,
                verdict: if n > b { Verdict::Slower } else { Verdict::Faster },
            })
        })
        .collect();

    let mut regressions = Vec::new();
    if !times_advisory {
        for r in rows.iter().filter(|r| r.verdict == Verdict::Slower) {
            regressions.push(format!("{}: time {} (interval {}..{})", r.name, signed_percent(r.change), signed_percent(r.interval[0]), signed_percent(r.interval[1])));
        }
    }
    if !counters_advisory {
        for c in counter_changes.iter().filter(|c| c.verdict == Verdict::Slower) {
            regressions.push(format!("{}: {} {} → {} ({})", c.pass, c.counter, c.base, c.new, c.change.map_or("new".to_owned(), signed_percent)));
        }
    }
    let inconclusive = !times_advisory && rows.iter().any(|r| r.verdict == Verdict::Inconclusive);
    let outcome = if !regressions.is_empty() {
        Outcome::Regression
    } else if inconclusive {
        Outcome::Inconclusive
    } else {
        Outcome::Pass
    };
    Ok(Comparison {
        new_scenario: new.scenario.clone(),
        base_scenario: base.scenario.clone(),
        new_testbed: new.testbed.clone(),
        base_testbed: base.testbed.clone(),
        testbed_differences,
        runs: (new.runs, base.runs),
        times_advisory,
        counters_advisory,
        options: *opts,
        paired_frames: pairs.len(),
        calibration,
        rows,
        counters_compared: totals.len(),
        counters_identical: identical,
        counter_changes,
        regressions,
        outcome,
    })
}

/// One time row over the paired frames: the median change where both runs have the row in
/// every frame, else the change of its total.
fn time_row(name: &str, pairs: &[(&super::BenchFrame, &super::BenchFrame)], calibration: &CalibrationCheck, opts: &CompareOptions) -> TimeRow {
    if pairs.iter().any(|(b, n)| !b.normalised.contains_key(name) || !n.normalised.contains_key(name)) {
        return amortised_row(name, pairs, calibration, opts);
    }
    let mut base_cu = Vec::new();
    let mut new_cu = Vec::new();
    let mut base_ms = Vec::new();
    let mut new_ms = Vec::new();
    let mut log_changes = Vec::new();
    for (b, n) in pairs {
        if let (Some(&x), Some(&y)) = (b.normalised.get(name), n.normalised.get(name))
            && x > 0.0
            && y > 0.0
        {
            log_changes.push((y / x).ln());
            base_cu.push(x);
            new_cu.push(y);
            base_ms.extend(raw_ms(b, name));
            new_ms.extend(raw_ms(n, name));
        }
    }
    let frames = log_changes.len();
    let (lo, hi) = stats::bootstrap_median_interval(&log_changes, stats::block_length(frames), opts.resamples, opts.confidence, seed(name));
    // The bootstrap above needed the frames in order; the median may sort them.
    let m = stats::median(&mut log_changes);
    let (verdict, why) = judge(m, lo, hi, frames, calibration, opts);
    TimeRow {
        name: name.to_owned(),
        frames,
        amortised: false,
        base_cu: stats::median(&mut base_cu),
        new_cu: stats::median(&mut new_cu),
        base_ms: stats::median(&mut base_ms),
        new_ms: stats::median(&mut new_ms),
        change: m.exp_m1(),
        interval: [lo.exp_m1(), hi.exp_m1()],
        verdict,
        why,
    }
}

/// A row for a pass that only some frames run: its total over every paired frame.
fn amortised_row(name: &str, pairs: &[(&super::BenchFrame, &super::BenchFrame)], calibration: &CalibrationCheck, opts: &CompareOptions) -> TimeRow {
    let cu = |f: &super::BenchFrame| f.normalised.get(name).copied().unwrap_or(0.0);
    let ms = |f: &super::BenchFrame| raw_ms(f, name).unwrap_or(0.0);
    let paired: Vec<(f64, f64)> = pairs.iter().map(|(b, n)| (cu(b), cu(n))).collect();
    let frames = paired.len();
    let (m, lo, hi) = stats::bootstrap_ratio_of_sums(&paired, stats::block_length(frames), opts.resamples, opts.confidence, seed(name));
    let mean = |v: &mut dyn Iterator<Item = f64>| v.sum::<f64>() / frames.max(1) as f64;
    let (mut verdict, mut why) = judge(m, lo, hi, frames, calibration, opts);
    let (base_cu, new_cu) = (mean(&mut paired.iter().map(|p| p.0)), mean(&mut paired.iter().map(|p| p.1)));
    let frame_cu = mean(&mut pairs.iter().map(|(b, _)| b.normalised.get("frame").copied().unwrap_or(0.0)));
    if !calibration.too_noisy && verdict != Verdict::Same && (new_cu - base_cu).abs() < AMORTISED_FRAME_FLOOR * frame_cu {
        verdict = Verdict::Same;
        why = format!("moves the frame's mean by under {:.1} %", 100.0 * AMORTISED_FRAME_FLOOR);
    }
    TimeRow {
        name: name.to_owned(),
        frames,
        amortised: true,
        base_cu,
        new_cu,
        base_ms: mean(&mut pairs.iter().map(|(b, _)| ms(b))),
        new_ms: mean(&mut pairs.iter().map(|(_, n)| ms(n))),
        change: m.exp_m1(),
        interval: [lo.exp_m1(), hi.exp_m1()],
        verdict,
        why,
    }
}

/// The verdict on a log change `m` with interval `lo..hi` over `frames` paired frames.
fn judge(m: f64, lo: f64, hi: f64, frames: usize, calibration: &CalibrationCheck, opts: &CompareOptions) -> (Verdict, String) {
    let t = opts.threshold.ln_1p();
    if calibration.too_noisy {
        (Verdict::Inconclusive, calibration.why())
    } else if frames < MIN_PAIRED_FRAMES {
        (Verdict::Inconclusive, format!("only {frames} paired frames (at least {MIN_PAIRED_FRAMES} are needed)"))
    } else if m > t {
        if lo > 0.0 { (Verdict::Slower, String::new()) } else { (Verdict::Inconclusive, "beyond the threshold, but the interval reaches zero".into()) }
    } else if m < -t {
        if hi < 0.0 { (Verdict::Faster, String::new()) } else { (Verdict::Inconclusive, "beyond the threshold, but the interval reaches zero".into()) }
    } else {
        (Verdict::Same, String::new())
    }
}
