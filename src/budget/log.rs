//! A recording's frame log: each frame's record appended to `frames.jsonl` as it is made, the
//! summary accumulated in a few bytes a frame, and `budget.json` assembled from the log at the
//! end, so that a recording's memory does not grow with its length.
//!
//! Invariant: the log holds the frames pushed, in order, one JSON object a line, each flushed
//! before `push` returns; a process killed at any moment leaves every finished frame's record.

use super::{BudgetHeader, FrameRecord, Summary};
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

/// The summary of frames seen one at a time. It keeps each frame's wall time (8 bytes), which
/// the nearest-rank percentiles need exactly, and running sums for the rest.
#[derive(Debug, Default, Clone)]
pub struct SummaryBuilder {
    wall_ms: Vec<f64>,
    over_budget: usize,
    gpu_ms_sum: f64,
    trees_sum: f64,
    trees_max: u64,
}

impl SummaryBuilder {
    /// Counts `frame` in.
    pub fn add(&mut self, frame: &FrameRecord) {
        self.wall_ms.push(frame.wall_ms);
        self.over_budget += usize::from(frame.over_budget);
        self.gpu_ms_sum += frame.gpu_ms;
        self.trees_sum += frame.trees_drawn as f64;
        self.trees_max = self.trees_max.max(frame.trees_drawn);
    }

    /// Frames counted so far.
    pub fn frames(&self) -> usize {
        self.wall_ms.len()
    }

    /// The summary of the frames counted, with the process's peak memory now.
    pub fn finish(mut self) -> Summary {
        let wall = &mut self.wall_ms;
        wall.sort_by(f64::total_cmp);
        let n = wall.len().max(1) as f64;
        Summary {
            frames: wall.len(),
            mean_ms: wall.iter().sum::<f64>() / n,
            p50_ms: super::percentile(wall, 50.0),
            p95_ms: super::percentile(wall, 95.0),
            p99_ms: super::percentile(wall, 99.0),
            max_ms: wall.last().copied().unwrap_or(0.0),
            over_budget_frames: self.over_budget,
            peak_memory_mib: super::peak_memory_mib(),
            trees_drawn_mean: self.trees_sum / n,
            trees_drawn_max: self.trees_max,
            mean_gpu_ms: self.gpu_ms_sum / n,
        }
    }
}

/// `frames.jsonl`, written as the frames are made, and the summary of what it holds.
pub struct FrameLog {
    file: BufWriter<File>,
    summary: SummaryBuilder,
}

impl FrameLog {
    /// A new, empty log at `path` (an older one there is replaced).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let file = BufWriter::new(File::create(path)?);
        Ok(FrameLog { file, summary: SummaryBuilder::default() })
    }

    /// Appends `frame` as one line and flushes it.
    pub fn push(&mut self, frame: &FrameRecord) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.file, frame)?;
        self.file.write_all(b"\n")?;
        self.file.flush()?;
        self.summary.add(frame);
        Ok(())
    }

    /// Frames logged so far.
    pub fn frames(&self) -> usize {
        self.summary.frames()
    }

    /// The summary of the frames logged.
    pub fn finish(self) -> Summary {
        self.summary.finish()
    }
}

/// The records of the log at `path`, in order. A last line cut short (the process was killed
/// while writing it) is left out; any other line that is not a frame record is an error.
pub fn read_frame_log(path: &Path) -> std::io::Result<Vec<FrameRecord>> {
    let text = std::fs::read_to_string(path)?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut frames = Vec::with_capacity(lines.len());
    for (n, line) in lines.iter().enumerate() {
        match serde_json::from_str::<FrameRecord>(line) {
            Ok(frame) => frames.push(frame),
            Err(_) if n + 1 == lines.len() && !text.ends_with('\n') => break,
            Err(e) => return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("line {}: not a frame record: {e}", n + 1))),
        }
    }
    Ok(frames)
}

/// Writes `budget.json` to `out`: `header`'s fields, then `"frames"` copied line by line from
/// the log at `log` (never all in memory). The log's lines are checked to be JSON objects, so
/// a log that was tampered with cannot make the file unreadable.
pub fn write_budget_json(out: &mut impl Write, header: &BudgetHeader, log: &Path) -> std::io::Result<()> {
    let serde_json::Value::Object(fields) = serde_json::to_value(header)? else {
        unreachable!("a struct serialises as an object")
    };
    out.write_all(b"{\n")?;
    for (key, value) in &fields {
        writeln!(out, "  {}: {},", serde_json::Value::from(key.as_str()), value)?;
    }
    out.write_all(b"  \"frames\": [")?;
    let mut first = true;
    for line in BufReader::new(File::open(log)?).lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        if !line.trim_start().starts_with('{') || serde_json::from_str::<serde::de::IgnoredAny>(&line).is_err() {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: a line is not a frame record", log.display())));
        }
        out.write_all(if first { b"\n    " } else { b",\n    " })?;
        out.write_all(line.as_bytes())?;
        first = false;
    }
    out.write_all(b"\n  ]\n}\n")?;
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::budget::{AdapterReport, BudgetReport};
    use std::collections::BTreeMap;

    fn frame(index: u64, wall_ms: f64) -> FrameRecord {
        FrameRecord {
            index,
            sim_time_s: index as f64 / 60.0,
            cpu_ms: 1.0,
            gpu_ms: wall_ms - 1.0,
            wall_ms,
            passes_ms: BTreeMap::from([("terrain".into(), wall_ms - 1.0)]),
            trees_drawn: index * 10,
            terrain_triangles: 100,
            over_budget: wall_ms > 16.67,
            rss_mib: Some(400.0),
        }
    }

    fn header() -> BudgetHeader {
        BudgetHeader {
            adapter: AdapterReport { name: "test".into(), backend: "vulkan".into(), driver: "d".into() },
            scenario: "s".into(),
            size: [64, 36],
            trees_mode: "hybrid".into(),
            dt_s: 1.0 / 60.0,
            budget_ms: 16.67,
            summary: SummaryBuilder::default().finish(),
            interrupted: true,
            resumed_at_frame: Some(2),
            frame_range: Some([0, 5]),
            host: Some("a".into()),
            merged_from: Vec::new(),
            resources: Default::default(),
        }
    }

    #[test]
    fn built_summary_equals_the_summary_of_the_whole_slice() {
        let frames: Vec<_> = [12.0, 30.0, 15.0, 9.5, 20.0, 16.0].iter().enumerate().map(|(k, &w)| frame(k as u64, w)).collect();
        let mut b = SummaryBuilder::default();
        frames.iter().for_each(|f| b.add(f));
        let (mut built, mut whole) = (b.finish(), Summary::of(&frames));
        (built.peak_memory_mib, whole.peak_memory_mib) = (None, None);
        assert_eq!(built, whole);
        assert_eq!((built.frames, built.over_budget_frames, built.max_ms, built.p50_ms), (6, 2, 30.0, 15.0));
        assert!((built.mean_gpu_ms - (102.5 / 6.0 - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn budget_json_from_the_log_reads_back_as_the_report() {
        let dir = std::env::temp_dir().join(format!("sylva-log-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frames.jsonl");
        let frames: Vec<_> = (0..5).map(|k| frame(k, 10.0 + k as f64)).collect();
        let mut log = FrameLog::create(&path).unwrap();
        frames.iter().for_each(|f| log.push(f).unwrap());
        assert_eq!(log.frames(), 5);
        // Flushed as pushed: the file holds every line before the log is finished.
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 5);
        let mut head = header();
        head.summary = log.finish();
        let mut json = Vec::new();
        write_budget_json(&mut json, &head, &path).unwrap();
        let back: BudgetReport = serde_json::from_slice(&json).unwrap();
        assert_eq!(back.header, head);
        assert_eq!(back.frames, frames);

        // An empty log gives an empty frame list; a corrupt line is refused, not copied.
        let empty = dir.join("empty.jsonl");
        FrameLog::create(&empty).unwrap();
        let mut json = Vec::new();
        write_budget_json(&mut json, &head, &empty).unwrap();
        assert!(serde_json::from_slice::<BudgetReport>(&json).unwrap().frames.is_empty());
        std::fs::write(&empty, "{\"index\": 0}\n{\"ind").unwrap();
        assert_eq!(write_budget_json(&mut Vec::new(), &head, &empty).unwrap_err().kind(), std::io::ErrorKind::InvalidData);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_log_cut_short_reads_back_to_its_last_whole_record() {
        let dir = std::env::temp_dir().join(format!("sylva-log-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frames.jsonl");
        let frames: Vec<_> = (0..3).map(|k| frame(k, 12.0)).collect();
        let mut log = FrameLog::create(&path).unwrap();
        frames.iter().for_each(|f| log.push(f).unwrap());
        assert_eq!(read_frame_log(&path).unwrap(), frames);
        let whole = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, &whole[..whole.len() - 20]).unwrap();
        assert_eq!(read_frame_log(&path).unwrap(), frames[..2]);
        // A bad line that is not the last one cut short is an error, not a silent gap.
        std::fs::write(&path, format!("garbage\n{whole}")).unwrap();
        assert_eq!(read_frame_log(&path).unwrap_err().kind(), std::io::ErrorKind::InvalidData);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
