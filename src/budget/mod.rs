//! The frame budget: per-frame CPU, GPU and wall times, the summary, and `budget.json`.
//!
//! Absolute milliseconds depend on the machine; compare ratios measured in one run.

mod gpu_timer;
mod log;
mod probe;
pub mod shard;

pub use gpu_timer::GpuTimer;
pub use log::{read_frame_log, write_budget_json, FrameLog, SummaryBuilder};
pub use shard::{FrameSelection, MergeError};

/// Most frames one run may render (a recording of them holds 8 bytes a frame in memory).
pub const MAX_RUN_FRAMES: u64 = 1_000_000;

/// One part of a merged recording.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MergedPart {
    /// Its frames [start, end).
    pub frame_range: [u64; 2],
    /// The machine it ran on (its host name), when known.
    pub host: Option<String>,
    /// The adapter it ran on.
    pub adapter: String,
}

/// This machine's host name (Linux: /proc/sys/kernel/hostname; else $HOSTNAME).
pub fn host_name() -> Option<String> {
    std::fs::read_to_string("/proc/sys/kernel/hostname").ok().or_else(|| std::env::var("HOSTNAME").ok()).map(|h| h.trim().to_owned()).filter(|h| !h.is_empty())
}
pub use probe::{PassProbe, PassWork, PipelineCounts, ProbedPass};

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The adapter a report was measured on.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AdapterReport {
    /// Adapter name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// Backend, e.g. "vulkan".
    pub backend: String,
    /// Driver name and version.
    pub driver: String,
}

/// One frame's measurements.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FrameRecord {
    /// Frame number k.
    pub index: u64,
    /// Simulation time k·dt, seconds.
    pub sim_time_s: f64,
    /// CPU time to update and encode the frame, ms.
    pub cpu_ms: f64,
    /// GPU time of all passes, ms (sum of `passes_ms`).
    pub gpu_ms: f64,
    /// Wall time from the start of the frame until the GPU finished it, ms.
    pub wall_ms: f64,
    /// GPU time per pass, ms.
    pub passes_ms: BTreeMap<String, f64>,
    /// Trees drawn.
    pub trees_drawn: u64,
    /// Terrain triangles submitted.
    pub terrain_triangles: u64,
    /// Whether `wall_ms` exceeded the budget.
    pub over_budget: bool,
    /// The process's resident memory after the frame, MiB (Linux: VmRSS; on lavapipe it holds
    /// the GPU's memory too); absent elsewhere. A flight's memory is bounded when this stops
    /// growing once every part of the flight has been seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rss_mib: Option<f64>,
}

impl FrameRecord {
    /// The costliest part of the frame: the slowest GPU pass, or "cpu" if encoding took longer.
    pub fn costliest(&self) -> (&str, f64) {
        self.passes_ms
            .iter()
            .map(|(k, &v)| (k.as_str(), v))
            .chain(std::iter::once(("cpu", self.cpu_ms)))
            .fold(("cpu", f64::MIN), |best, x| if x.1 > best.1 { x } else { best })
    }
}

/// Statistics of the frames' wall times.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// Frames measured.
    pub frames: usize,
    /// Mean wall time, ms.
    pub mean_ms: f64,
    /// Median wall time (nearest rank), ms.
    pub p50_ms: f64,
    /// 95th percentile, ms.
    pub p95_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Slowest frame, ms.
    pub max_ms: f64,
    /// Frames over budget.
    pub over_budget_frames: usize,
    /// Peak resident memory of the process so far, MiB (Linux: VmHWM); `null` elsewhere.
    pub peak_memory_mib: Option<f64>,
    /// Mean trees drawn per frame.
    pub trees_drawn_mean: f64,
    /// Most trees drawn in a frame.
    pub trees_drawn_max: u64,
    /// Mean GPU time of all passes, ms.
    #[serde(default)]
    pub mean_gpu_ms: f64,
}

/// A size line of /proc/self/status (`VmHWM`, `VmRSS`) in MiB (Linux only).
fn status_mib(key: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The process's peak resident set size in MiB, from /proc/self/status (Linux only).
pub fn peak_memory_mib() -> Option<f64> {
    status_mib("VmHWM:")
}

/// The process's resident set size now, MiB (Linux only).
pub fn resident_memory_mib() -> Option<f64> {
    status_mib("VmRSS:")
}

/// Nearest-rank percentile `p` (0–100] of sorted values; 0 for none.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl Summary {
    /// Summary of `frames`.
    pub fn of(frames: &[FrameRecord]) -> Self {
        let mut builder = SummaryBuilder::default();
        frames.iter().for_each(|f| builder.add(f));
        builder.finish()
    }
}

/// Everything in `budget.json` but the frames: what a recording was, and its summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BudgetHeader {
    /// Where it was measured.
    pub adapter: AdapterReport,
    /// Scenario name.
    pub scenario: String,
    /// Image size [w, h].
    pub size: [u32; 2],
    /// How trees were drawn ("none" while the scene has no trees).
    pub trees_mode: String,
    /// Fixed timestep, s.
    pub dt_s: f64,
    /// Budget per frame, ms.
    pub budget_ms: f64,
    /// Statistics over the frames.
    pub summary: Summary,
    /// Whether the run was stopped (SIGINT or SIGTERM) before its last frame: `frames` holds
    /// those done. `sylva fly --resume` continues it.
    #[serde(default)]
    pub interrupted: bool,
    /// The frame a resumed run went on from: the frames before it were rendered (and timed)
    /// by the run it continued.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_at_frame: Option<u64>,
    /// The flythrough's frames [start, end) the run covers (`fly --frames A..B`, `--shard`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_range: Option<[u64; 2]>,
    /// The machine it ran on (its host name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// The parts a merged report was joined from (`sylva budget merge`); empty for one run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<MergedPart>,
    /// What the run built: its pipelines and light fields (`sylva plan` says which beforehand).
    #[serde(default)]
    pub resources: Resources,
}

/// The GPU resources a run built, as `budget.json` records them.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Resources {
    /// Every render pipeline compiled, by name (e.g. `forest hybrid near`, `terrain shade`).
    pub pipelines: Vec<String>,
    /// Every light field the run used, with where it came from.
    pub light_fields: Vec<LightFieldUse>,
}

/// One species' light field in a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LightFieldUse {
    /// The species.
    pub species: String,
    /// Loaded from the cache (true) or baked (false).
    pub from_cache: bool,
}

/// The content of `budget.json`: the header's fields and every frame. `fly` writes it from its
/// frame log ([`write_budget_json`]); this type reads it back.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BudgetReport {
    /// What the recording was, and its summary.
    #[serde(flatten)]
    pub header: BudgetHeader,
    /// Every frame.
    pub frames: Vec<FrameRecord>,
}

impl BudgetHeader {
    /// The one-paragraph summary the command line prints.
    pub fn summary_text(&self) -> String {
        let s = &self.summary;
        let mut hosts: Vec<&str> = self.merged_from.iter().map(|p| p.host.as_deref().unwrap_or("an unnamed machine")).collect();
        hosts.sort_unstable();
        hosts.dedup();
        let merged = match (self.merged_from.len(), hosts.len()) {
            (0, _) => String::new(),
            (n, 1) => format!(" (merged from {n} parts, all run on {}: times compare)", hosts[0]),
            (n, m) => format!(" (merged from {n} parts run on {m} machines, {}: compare times within a part only)", hosts.join(", ")),
        };
        format!(
            "budget {b:.2} ms ({fps:.0} fps) on {a} ({be}), {w}×{h}: {n} frames, frame time p50 {p50:.2} ms, p95 {p95:.2} ms, p99 {p99:.2} ms, max {max:.2} ms, mean GPU {gpu:.2} ms; {o} of {n} frames over budget; trees drawn {tm:.0} a frame (at most {tx}); peak memory {mem}",
            b = self.budget_ms,
            fps = 1000.0 / self.budget_ms,
            a = self.adapter.name,
            be = self.adapter.backend,
            w = self.size[0],
            h = self.size[1],
            n = s.frames,
            p50 = s.p50_ms,
            p95 = s.p95_ms,
            p99 = s.p99_ms,
            max = s.max_ms,
            gpu = s.mean_gpu_ms,
            o = s.over_budget_frames,
            tm = s.trees_drawn_mean,
            tx = s.trees_drawn_max,
            mem = s.peak_memory_mib.map_or_else(|| "unknown".to_owned(), |m| format!("{m:.0} MiB")),
        ) + &merged
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(wall_ms: f64, budget: f64) -> FrameRecord {
        FrameRecord {
            index: 0,
            sim_time_s: 0.0,
            cpu_ms: 1.0,
            gpu_ms: 2.0,
            wall_ms,
            passes_ms: BTreeMap::from([("sky".into(), 0.5), ("terrain".into(), 1.5)]),
            trees_drawn: 0,
            terrain_triangles: 0,
            over_budget: wall_ms > budget,
            rss_mib: None,
        }
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 95.0), 95.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&v, 100.0), 100.0);
        assert_eq!(percentile(&[7.0], 50.0), 7.0);
        assert_eq!(percentile(&[], 50.0), 0.0);
    }

    #[test]
    fn summary_counts_frames_over_budget() {
        let frames: Vec<_> = [10.0, 20.0, 15.0, 30.0].iter().map(|&w| frame(w, 16.67)).collect();
        let s = Summary::of(&frames);
        assert_eq!(s.frames, 4);
        assert_eq!(s.over_budget_frames, 2);
        assert_eq!(s.max_ms, 30.0);
        assert_eq!(s.p50_ms, 15.0);
        assert!((s.mean_ms - 18.75).abs() < 1e-12);
        if cfg!(target_os = "linux") {
            assert!(s.peak_memory_mib.is_some_and(|m| m > 1.0));
        }
    }

    #[test]
    fn costliest_part_is_the_slowest_pass_or_the_cpu() {
        let mut f = frame(5.0, 16.67);
        assert_eq!(f.costliest(), ("terrain", 1.5));
        f.cpu_ms = 3.0;
        assert_eq!(f.costliest(), ("cpu", 3.0));
    }
}
