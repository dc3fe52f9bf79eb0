//! The frame-budget regression gate: what `sylva bench` measures (`bench.json`), on which
//! testbed, and how two runs compare.
//!
//! The gate rests on two legs. **Counters** (draw calls, instances, trees, triangles, texture
//! memory, and the adapter's pipeline statistics) are deterministic and compared exactly.
//! **Times** are divided by a calibration workload run between frames (calibration units,
//! "cu"), paired frame by frame with the baseline, and judged by a block bootstrap; a noisy
//! calibration gives "inconclusive", never a guess. The host that runs it is
//! `app::bench`.

pub mod calibration;
pub mod compare;
pub mod plot;
pub mod stats;
mod table;
#[cfg(test)]
mod tests;

pub use calibration::CALIBRATION_WGSL;

use crate::budget::{AdapterReport, PassWork, PipelineCounts};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Version of the `bench.json` layout; a file of another version is refused.
pub const FORMAT: u32 = 1;

/// Where a bench ran. Times compare only between runs of one testbed; the sylva version is
/// recorded but not matched (comparing two versions is what the gate is for).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Testbed {
    /// Adapter name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub adapter: String,
    /// Backend, e.g. "vulkan".
    pub backend: String,
    /// Driver and its version, e.g. "llvmpipe Mesa 22.3.6 (LLVM 15.0.6)": Mesa and LLVM for lavapipe.
    pub driver: String,
    /// CPU model (Linux: /proc/cpuinfo's "model name"; elsewhere the architecture).
    pub cpu: String,
    /// Cores the process may use.
    pub cores: usize,
    /// `LP_NUM_THREADS` (llvmpipe's rasteriser threads), as set; `None` when unset.
    pub lp_num_threads: Option<String>,
    /// Image size [w, h].
    pub size: [u32; 2],
    /// How trees were drawn.
    pub trees_mode: String,
    /// The sylva that ran it.
    pub sylva_version: String,
}

impl Testbed {
    /// This machine's testbed for a run on `adapter` at `size` drawing trees as `trees_mode`.
    pub fn here(adapter: &AdapterReport, size: (u32, u32), trees_mode: &str) -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| s.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split_once(':')).map(|(_, v)| v.trim().to_owned()))
            .unwrap_or_else(|| std::env::consts::ARCH.to_owned());
        Testbed {
            adapter: adapter.name.clone(),
            backend: adapter.backend.clone(),
            driver: adapter.driver.clone(),
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            lp_num_threads: std::env::var("LP_NUM_THREADS").ok(),
            size: [size.0, size.1],
            trees_mode: trees_mode.to_owned(),
            sylva_version: env!("CARGO_PKG_VERSION").to_owned(),
        }
    }

    /// The fields in which `other` differs from this testbed, as "field: this vs other": the
    /// machine's (adapter, backend, driver, CPU, cores, `LP_NUM_THREADS`) and then the
    /// workload's (size, trees). The sylva version is not compared. Empty: the same.
    pub fn differences(&self, other: &Testbed) -> Vec<String> {
        let mut d = self.machine_differences(other);
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("{name}: {a} vs {b}"));
            }
        };
        field("size", format!("{}x{}", self.size[0], self.size[1]), format!("{}x{}", other.size[0], other.size[1]));
        field("trees", self.trees_mode.clone(), other.trees_mode.clone());
        d
    }

    /// The machine's differences alone: where these differ, times are not comparable.
    pub fn machine_differences(&self, other: &Testbed) -> Vec<String> {
        let mut d = Vec::new();
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("{name}: {a} vs {b}"));
            }
        };
        field("adapter", self.adapter.clone(), other.adapter.clone());
        field("backend", self.backend.clone(), other.backend.clone());
        field("driver", self.driver.clone(), other.driver.clone());
        field("cpu", self.cpu.clone(), other.cpu.clone());
        field("cores", self.cores.to_string(), other.cores.to_string());
        let threads = |t: &Option<String>| t.clone().unwrap_or_else(|| "unset".into());
        field("LP_NUM_THREADS", threads(&self.lp_num_threads), threads(&other.lp_num_threads));
        d
    }

    /// Whether the adapter's counts are comparable: the same adapter, backend and driver (its
    /// pipeline statistics depend on the rasteriser, not on the CPU or its threads).
    pub fn same_adapter(&self, other: &Testbed) -> bool {
        (&self.adapter, &self.backend, &self.driver) == (&other.adapter, &other.backend, &other.driver)
    }
}

/// One pass's work counters in one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassCounters {
    /// Draw calls and instances sylva recorded.
    pub work: PassWork,
    /// The adapter's pipeline statistics; absent where it has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<PipelineCounts>,
}

/// One measured frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchFrame {
    /// Frame number k of the flythrough.
    pub index: u64,
    /// Simulation time k·dt, s.
    pub sim_time_s: f64,
    /// The calibration time this frame is divided by (the nearest measurement), ms.
    pub calibration_ms: f64,
    /// Wall time of the frame, ms (as in `budget.json`).
    pub wall_ms: f64,
    /// CPU time to update and encode it, ms.
    pub cpu_ms: f64,
    /// GPU time per pass, ms.
    pub passes_ms: BTreeMap<String, f64>,
    /// Every pass's time, and "frame" (the wall time), over `calibration_ms`: calibration
    /// units. The CPU's encode time is not normalised: the calibration is a GPU workload, and
    /// on a loaded machine the two slow down unalike.
    pub normalised: BTreeMap<String, f64>,
    /// Work counters per pass.
    pub counters: BTreeMap<String, PassCounters>,
    /// Trees in view.
    pub trees_drawn: u64,
    /// Tree instances drawn by each mode's pipeline.
    pub trees_by_mode: BTreeMap<String, u64>,
    /// Terrain triangles submitted.
    pub terrain_triangles: u64,
}

/// One calibration measurement, taken before frame `before_frame`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSample {
    /// The frame it was taken before.
    pub before_frame: u64,
    /// Median of the workload's runs, ms.
    pub ms: f64,
}

/// The calibration over a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSummary {
    /// Frames between measurements.
    pub every_frames: u64,
    /// Runs of the workload per measurement.
    pub repeats: usize,
    /// Median over the measured frames' samples, ms.
    pub median_ms: f64,
    /// Coefficient of variation of those samples: how steady the machine was.
    pub cv: f64,
    /// Their robust coefficient of variation (median absolute deviation): how steady the
    /// machine was most of the time. The gate judges noise by this one.
    pub robust_cv: f64,
    /// Every measurement, warm-up included.
    pub samples: Vec<CalibrationSample>,
}

/// The content of `bench.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// Layout version ([`FORMAT`]).
    pub format: u32,
    /// Where it ran.
    pub testbed: Testbed,
    /// Scenario name.
    pub scenario: String,
    /// Frames rendered, warm-up included.
    pub frames_rendered: u64,
    /// Warm-up frames rendered first and dropped.
    pub warmup: u64,
    /// Runs of the flythrough whose fastest frame each frame keeps (`sylva bench --runs`); 1
    /// in reports that predate the option.
    #[serde(default = "one_run")]
    pub runs: u32,
    /// Whether the adapter gave pipeline statistics.
    pub pipeline_statistics: bool,
    /// Bytes of the renderer's textures (shadow maps, terrain, light fields).
    pub texture_bytes: u64,
    /// The calibration.
    pub calibration: CalibrationSummary,
    /// The measured frames, in order.
    pub frames: Vec<BenchFrame>,
}

fn one_run() -> u32 {
    1
}

/// Why a bench file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BenchFileError {
    /// It could not be read or written.
    #[error("{path}: {source}", path = .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// It is not a bench report.
    #[error("{path}:{line}:{column}: not a sylva bench report: {message}", path = .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Line of the error.
        line: usize,
        /// Column of the error.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// It is a bench report of another layout, or holds no frames.
    #[error("{path}: {message}", path = .path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Largest bench file read: far more than 100,000 frames; anything larger is not a report.
const MAX_FILE_BYTES: u64 = 512 << 20;

impl BenchReport {
    /// Reads and checks `bench.json` (or a baseline).
    pub fn load(path: &Path) -> Result<Self, BenchFileError> {
        let io = |source| BenchFileError::Io { path: path.to_owned(), source };
        let len = std::fs::metadata(path).map_err(io)?.len();
        if len > MAX_FILE_BYTES {
            return Err(BenchFileError::Invalid { path: path.to_owned(), message: format!("{len} bytes: too large for a bench report") });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        let report: BenchReport = serde_json::from_str(&text).map_err(|e| BenchFileError::Parse {
            path: path.to_owned(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let invalid = |message: String| Err(BenchFileError::Invalid { path: path.to_owned(), message });
        if report.format != FORMAT {
            return invalid(format!("bench report format {} (this sylva reads format {FORMAT}): run the bench again", report.format));
        }
        if report.frames.is_empty() {
            return invalid("the report holds no measured frames".into());
        }
        let finite = report.frames.iter().all(|f| f.normalised.values().chain([&f.calibration_ms, &f.wall_ms]).all(|v| v.is_finite() && *v >= 0.0));
        if !finite {
            return invalid("a frame holds a negative or non-finite time".into());
        }
        Ok(report)
    }

    /// Writes the report as pretty JSON to `path`.
    pub fn save(&self, path: &Path) -> Result<(), BenchFileError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| BenchFileError::Io { path: dir.to_owned(), source })?;
        }
        let json = serde_json::to_string_pretty(self).expect("the report serialises");
        std::fs::write(path, json).map_err(|source| BenchFileError::Io { path: path.to_owned(), source })
    }

    /// Every work counter of `frame` as (pass, counter, value): per pass the draws,
    /// instances and pipeline statistics; the forest's trees per mode; and for the frame the
    /// trees in view, terrain triangles and texture bytes.
    pub fn counter_values(&self, frame: &BenchFrame) -> Vec<(String, String, u64)> {
        let mut v = Vec::new();
        for (pass, c) in &frame.counters {
            let mut push = |name: &str, value: u64| v.push((pass.clone(), name.to_owned(), value));
            push("draws", c.work.draws);
            push("instances", c.work.instances);
            if let Some(p) = c.pipeline {
                push("vertex invocations", p.vertex_invocations);
                push("clipper invocations", p.clipper_invocations);
                push("primitives", p.primitives);
                push("fragment invocations", p.fragment_invocations);
            }
        }
        for (mode, n) in &frame.trees_by_mode {
            v.push(("forest".into(), format!("trees as {mode}"), *n));
        }
        v.push(("frame".into(), "trees in view".into(), frame.trees_drawn));
        v.push(("frame".into(), "terrain triangles".into(), frame.terrain_triangles));
        v.push(("frame".into(), "texture bytes".into(), self.texture_bytes));
        v
    }

    /// The paragraph `sylva bench` prints.
    pub fn summary_text(&self) -> String {
        let c = &self.calibration;
        let rows: Vec<String> = self.medians().iter().map(|(row, ms, cu)| format!("{row} {ms:.2} ms = {cu:.3} cu")).collect();
        let trees = self.frames.iter().map(|f| f.trees_drawn as f64).sum::<f64>() / self.frames.len().max(1) as f64;
        let tail = self.frame_tail();
        let runs = if self.runs > 1 { format!(", each the fastest of {} runs", self.runs) } else { String::new() };
        format!(
            "bench of {} on {} ({}), {}x{}, trees {}: {} frames measured after {} warm-up frames{runs}; calibration median {:.3} ms, CV {:.1}% (robust {:.1}%) over {} samples; medians: {}; frame p95 {:.3} cu, p99 {:.3} cu, p99/p50 {:.3}; {} trees in view a frame, {:.1} MiB of textures, pipeline statistics {}",
            self.scenario,
            self.testbed.adapter,
            self.testbed.driver,
            self.testbed.size[0],
            self.testbed.size[1],
            self.testbed.trees_mode,
            self.frames.len(),
            self.warmup,
            c.median_ms,
            100.0 * c.cv,
            100.0 * c.robust_cv,
            c.samples.iter().filter(|s| s.before_frame >= self.warmup).count(),
            rows.join(", "),
            tail[1],
            tail[2],
            tail[2] / tail[0].max(1e-12),
            trees.round(),
            self.texture_bytes as f64 / (1024.0 * 1024.0),
            if self.pipeline_statistics { "recorded" } else { "not offered by the adapter" },
        )
    }

    /// The frame's normalised time at the 50th, 95th and 99th percentiles (nearest rank, as `budget.json`'s) over
    /// the measured frames, calibration units.
    pub fn frame_tail(&self) -> [f64; 3] {
        let mut cu: Vec<f64> = self.frames.iter().map(|f| f.normalised.get("frame").copied().unwrap_or(0.0)).collect();
        cu.sort_by(f64::total_cmp);
        [50.0, 95.0, 99.0].map(|p| crate::budget::percentile(&cu, p))
    }

    /// The median of each time row over the measured frames, ms and calibration units:
    /// (row, ms, cu), passes first, then "frame".
    pub fn medians(&self) -> Vec<(String, f64, f64)> {
        let mut rows: Vec<String> = self.frames.iter().flat_map(|f| f.normalised.keys().cloned()).collect();
        rows.sort_by_key(|r| crate::bench::compare::row_order(r));
        rows.dedup();
        rows.into_iter()
            .map(|row| {
                let mut ms: Vec<f64> = self.frames.iter().filter_map(|f| raw_ms(f, &row)).collect();
                let mut cu: Vec<f64> = self.frames.iter().filter_map(|f| f.normalised.get(&row).copied()).collect();
                let (ms, cu) = (stats::median(&mut ms), stats::median(&mut cu));
                (row, ms, cu)
            })
            .collect()
    }
}

/// Where `sylva bench bless` stores a baseline of `testbed` by default:
/// `bench/baseline-lavapipe.json` on lavapipe, else `bench/baseline-<adapter name>.json`.
pub fn default_baseline_path(testbed: &Testbed) -> PathBuf {
    let name = if testbed.adapter.contains("llvmpipe") {
        "lavapipe".to_owned()
    } else {
        let slug: String = testbed.adapter.to_lowercase().chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '-' }).collect();
        slug.split('-').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("-")
    };
    Path::new("bench").join(format!("baseline-{name}.json"))
}

/// The raw milliseconds of `row` in `frame` ("frame" is the wall time).
pub fn raw_ms(frame: &BenchFrame, row: &str) -> Option<f64> {
    match row {
        "frame" => Some(frame.wall_ms),
        pass => frame.passes_ms.get(pass).copied(),
    }
}
