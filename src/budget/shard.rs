//! Which frames a recording covers, and joining the recordings of parts of one flythrough.
//!
//! A long recording is split into contiguous ranges of frames rendered on several machines
//! (a Kubernetes Indexed Job, a Slurm job array). Each part writes its frames under their
//! global numbers and its budget as `budget-A-B.json` with `frames-A-B.jsonl`, so that parts
//! can share one folder; `merge` joins them into one `budget.json`.

use super::{read_frame_log, BudgetHeader, BudgetReport, FrameRecord, SummaryBuilder};
use std::path::{Path, PathBuf};

/// Which frames of the flythrough a run renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameSelection {
    /// The first N (with `--loop`, N in all).
    First(u64),
    /// Frames `start..end` (end excluded).
    Range(u64, u64),
    /// The `index`-th (from 0) of `count` contiguous, nearly equal ranges of the flythrough.
    Shard {
        /// Which part, 0 ≤ index < count.
        index: u64,
        /// How many parts.
        count: u64,
    },
}

impl FrameSelection {
    /// The frames `start..end` this selection picks of a flythrough of `total` frames (a range
    /// is cut at the end; a shard of more parts than frames may be empty).
    pub fn frames_of(self, total: u64) -> (u64, u64) {
        match self {
            FrameSelection::First(n) => (0, n.min(total)),
            FrameSelection::Range(a, b) => (a.min(total), b.min(total)),
            FrameSelection::Shard { index, count } => {
                let at = |i: u64| (u128::from(total) * u128::from(i) / u128::from(count)) as u64;
                (at(index), at(index + 1))
            }
        }
    }

    /// Whether the run writes a part's files (`budget-A-B.json`) rather than `budget.json`.
    pub fn is_part(self) -> bool {
        !matches!(self, FrameSelection::First(_))
    }

    /// `--frames`: "N" (the first N) or "A..B" (frames A to B − 1).
    pub fn parse_frames(s: &str) -> Result<Self, String> {
        let number = |t: &str| t.trim().parse::<u64>().map_err(|_| format!("expected N or A..B (frame numbers), got {s:?}"));
        match s.split_once("..") {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a >= b || b > super::MAX_RUN_FRAMES {
                    return Err(format!("a range A..B needs A < B ≤ {}, got {s}", super::MAX_RUN_FRAMES));
                }
                Ok(FrameSelection::Range(a, b))
            }
            None => match number(s)? {
                n @ 1..=super::MAX_RUN_FRAMES => Ok(FrameSelection::First(n)),
                n => Err(format!("--frames must be from 1 to {}, got {n}", super::MAX_RUN_FRAMES)),
            },
        }
    }

    /// `--shard I/N`: part I (from 0) of N.
    pub fn parse_shard(s: &str) -> Result<Self, String> {
        let bad = || format!("expected I/N with 0 ≤ I < N ≤ 100000, got {s:?}");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse::<u64>().map_err(|_| bad())?, n.trim().parse::<u64>().map_err(|_| bad())?);
        if count == 0 || index >= count || count > 100_000 {
            return Err(bad());
        }
        Ok(FrameSelection::Shard { index, count })
    }

    /// The shard a batch system gives this process, from its environment (`var` reads a
    /// variable): a Slurm job array's `SLURM_ARRAY_TASK_ID` (less `SLURM_ARRAY_TASK_MIN`) of
    /// `SLURM_ARRAY_TASK_COUNT`, or a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` of
    /// `JOB_COMPLETIONS` (which Kubernetes does not set: the Job sets it to its completions).
    pub fn from_env(var: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let number = |key: &str| -> Result<Option<u64>, String> {
            var(key).map(|v| v.trim().parse::<u64>().map_err(|_| format!("{key}={v:?} is not a whole number"))).transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")?;
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            return Self::parse_shard(&format!("{}/{count}", id.checked_sub(min).ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?));
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("JOB_COMPLETIONS")?.ok_or("JOB_COMPLETION_INDEX is set but JOB_COMPLETIONS is not: set it in the Job to .spec.completions")?;
            return Self::parse_shard(&format!("{index}/{count}"));
        }
        Err("--shard-from-env: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set".into())
    }
}

/// The budget and frame log of a run of frames `start..end`: `budget.json` and `frames.jsonl`
/// for a whole run, `budget-A-B.json` and `frames-A-B.jsonl` for a part.
pub fn run_files(dir: &Path, part: Option<(u64, u64)>) -> (PathBuf, PathBuf) {
    match part {
        None => (dir.join("budget.json"), dir.join("frames.jsonl")),
        Some((a, b)) => (dir.join(format!("budget-{a}-{b}.json")), dir.join(format!("frames-{a}-{b}.jsonl"))),
    }
}

/// Why parts could not be merged.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}", path = .path.display())]
pub struct MergeError {
    /// The part, or folder, at fault.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

/// A part found: its budget file, its header, its frames.
struct Part {
    path: PathBuf,
    header: BudgetHeader,
    frames: Vec<FrameRecord>,
}

fn part_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, MergeError> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_file() {
            files.push(input.clone());
            continue;
        }
        let entries = std::fs::read_dir(input).map_err(|e| MergeError { path: input.clone(), message: e.to_string() })?;
        let mut found: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("budget-") && n.to_string_lossy().ends_with(".json")))
            .collect();
        if found.is_empty() {
            return Err(MergeError { path: input.clone(), message: "no part's budget (budget-A-B.json) in this folder".into() });
        }
        found.sort();
        files.extend(found);
    }
    Ok(files)
}

fn read_part(path: &Path) -> Result<Part, MergeError> {
    let fail = |message: String| MergeError { path: path.to_owned(), message };
    let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let header: BudgetHeader = serde_json::from_reader(std::io::BufReader::new(file)).map_err(|e| fail(format!("not a budget: {e}")))?;
    let [a, b] = header.frame_range.ok_or_else(|| fail("no frame_range: not a part of a recording".into()))?;
    if header.interrupted {
        return Err(fail(format!("the part of frames {a}..{b} was interrupted: resume it first (sylva fly … --resume)")));
    }
    let log = path.with_file_name(format!("frames-{a}-{b}.jsonl"));
    let frames = read_frame_log(&log).map_err(|e| MergeError { path: log.clone(), message: e.to_string() })?;
    if !frames.iter().map(|f| f.index).eq(a..b) {
        return Err(MergeError { path: log, message: format!("its frames are not frames {a}..{b} in order") });
    }
    Ok(Part { path: path.to_owned(), header, frames })
}

/// Joins the parts in `inputs` (part budget files, or folders holding them) into one report:
/// they must be runs of the same scenario, size, tree mode and timestep, none interrupted, whose
/// ranges follow one another from frame 0 without a gap or an overlap. The summary is made
/// anew over every frame; `merged_from` lists the parts, with the machine each ran on.
pub fn merge(inputs: &[PathBuf]) -> Result<BudgetReport, MergeError> {
    let mut parts = part_files(inputs)?.iter().map(|p| read_part(p)).collect::<Result<Vec<_>, _>>()?;
    parts.sort_by_key(|p| p.header.frame_range.map(|r| r[0]));
    let first = parts.first().ok_or_else(|| MergeError { path: PathBuf::from("."), message: "nothing to merge".into() })?;
    let key = |h: &BudgetHeader| (h.scenario.clone(), h.size, h.trees_mode.clone(), h.dt_s, h.budget_ms);
    let mut next = 0;
    for p in &parts {
        let [a, b] = p.header.frame_range.expect("read_part checked");
        if key(&p.header) != key(&first.header) {
            return Err(MergeError { path: p.path.clone(), message: format!("a run of {} at {}x{}, trees {}; the first part is of {} at {}x{}, trees {}", p.header.scenario, p.header.size[0], p.header.size[1], p.header.trees_mode, first.header.scenario, first.header.size[0], first.header.size[1], first.header.trees_mode) });
        }
        if a != next {
            let what = if a > next { format!("frames {next}..{a} are missing") } else { format!("frames {a}..{next} are in two parts") };
            return Err(MergeError { path: p.path.clone(), message: format!("this part starts at frame {a}: {what}") });
        }
        next = b;
    }
    let mut summary = SummaryBuilder::default();
    parts.iter().flat_map(|p| &p.frames).for_each(|f| summary.add(f));
    let mut summary = summary.finish();
    summary.peak_memory_mib = parts.iter().filter_map(|p| p.header.summary.peak_memory_mib).reduce(f64::max);
    let merged_from = parts.iter().map(|p| super::MergedPart { frame_range: p.header.frame_range.expect("checked"), host: p.header.host.clone(), adapter: p.header.adapter.name.clone() }).collect();
    let header = BudgetHeader { summary, frame_range: Some([0, next]), merged_from, interrupted: false, resumed_at_frame: None, ..first.header.clone() };
    Ok(BudgetReport { header, frames: parts.into_iter().flat_map(|p| p.frames).collect() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_flythrough_in_contiguous_nearly_equal_ranges() {
        let ranges: Vec<_> = (0..3).map(|index| FrameSelection::Shard { index, count: 3 }.frames_of(1201)).collect();
        assert_eq!(ranges, [(0, 400), (400, 800), (800, 1201)]);
        let tiny: Vec<_> = (0..4).map(|index| FrameSelection::Shard { index, count: 4 }.frames_of(2)).collect();
        assert_eq!(tiny, [(0, 0), (0, 1), (1, 1), (1, 2)]);
        assert_eq!(FrameSelection::Range(10, 5000).frames_of(1201), (10, 1201));
        assert_eq!(FrameSelection::First(40).frames_of(1201), (0, 40));
    }

    #[test]
    fn flags_and_batch_systems_name_the_frames() {
        assert_eq!(FrameSelection::parse_frames("40"), Ok(FrameSelection::First(40)));
        assert_eq!(FrameSelection::parse_frames("10..20"), Ok(FrameSelection::Range(10, 20)));
        for bad in ["0", "20..10", "5..5", "a..b", "..3", "1000001", "-3"] {
            assert!(FrameSelection::parse_frames(bad).is_err(), "{bad}");
        }
        assert_eq!(FrameSelection::parse_shard("2/3"), Ok(FrameSelection::Shard { index: 2, count: 3 }));
        for bad in ["3/3", "1/0", "x/2", "1", "-1/2"] {
            assert!(FrameSelection::parse_shard(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| move |k: &str| pairs.iter().find(|p| p.0 == k).map(|p| p.1.to_owned());
        assert_eq!(FrameSelection::from_env(env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "3")])), Ok(FrameSelection::Shard { index: 2, count: 3 }));
        // `--array=1-3`: ids 1 to 3.
        assert_eq!(FrameSelection::from_env(env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "3"), ("SLURM_ARRAY_TASK_MIN", "1")])), Ok(FrameSelection::Shard { index: 2, count: 3 }));
        assert_eq!(FrameSelection::from_env(env(&[("JOB_COMPLETION_INDEX", "0"), ("JOB_COMPLETIONS", "3")])), Ok(FrameSelection::Shard { index: 0, count: 3 }));
        assert!(FrameSelection::from_env(env(&[("JOB_COMPLETION_INDEX", "0")])).unwrap_err().contains("JOB_COMPLETIONS"));
        assert!(FrameSelection::from_env(env(&[])).is_err());
        assert!(FrameSelection::from_env(env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "3")])).is_err());
    }
}
