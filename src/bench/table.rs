//! The comparison as people read it: the table `sylva bench compare` prints, and the same as
//! markdown for a CI summary (`compare.md`).

use super::compare::{signed_percent, CalibrationCheck, Comparison, Outcome, TimeRow, Verdict, COUNTER_TOLERANCE, INCONCLUSIVE_EXIT, REGRESSION_EXIT};

impl CalibrationCheck {
    /// Why times are not judged, when they are not.
    pub(super) fn why(&self) -> String {
        let cv = self.base_cv.max(self.new_cv);
        if cv > self.max_cv {
            format!("calibration too noisy (robust CV {:.1}% > {:.0}%)", 100.0 * cv, 100.0 * self.max_cv)
        } else {
            format!("the machine changed between the runs (calibration {} > ±{:.0}%)", signed_percent(self.shift), 100.0 * self.max_shift)
        }
    }
}

impl Comparison {
    fn verdict_text(&self, r: &TimeRow) -> String {
        let mut v = r.verdict.word().to_owned();
        if self.times_advisory {
            v.push_str(" (advisory)");
        }
        if !r.why.is_empty() {
            v.push_str(&format!(": {}", r.why));
        }
        v
    }

    fn outcome_text(&self) -> String {
        match self.outcome {
            Outcome::Pass => format!("no regression (exit 0){}", if self.times_advisory { "; times advisory: another testbed" } else { "" }),
            Outcome::Regression => format!("REGRESSION (exit {REGRESSION_EXIT}): {}", self.regressions.join("; ")),
            Outcome::Inconclusive => format!("inconclusive (exit {INCONCLUSIVE_EXIT}): no regression found, but not every time could be judged"),
        }
    }

    fn header_lines(&self) -> Vec<String> {
        let t = &self.new_testbed;
        let mut lines = vec![format!(
            "{} paired frames of {} against {}; threshold {:.0}%, {:.0}% intervals",
            self.paired_frames,
            self.new_scenario,
            self.base_scenario,
            100.0 * self.options.threshold,
            100.0 * self.options.confidence
        )];
        if self.testbed_differences.is_empty() {
            lines.push(format!("testbed: the same ({}, {}, {}, {} cores, {}x{}, {})", t.adapter, t.driver, t.cpu, t.cores, t.size[0], t.size[1], t.trees_mode));
        } else if !self.times_advisory {
            lines.push(format!("testbed: the same machine; the workload differs ({}), and is judged as a change", self.testbed_differences.join("; ")));
        } else {
            lines.push(format!(
                "testbed differs ({}): time verdicts are advisory{}",
                self.testbed_differences.join("; "),
                if self.counters_advisory { ", and so are the counters" } else { "; the counters still decide" }
            ));
        }
        if self.runs.0 != self.runs.1 {
            // The fastest of several runs sheds the machine's stalls that one run keeps: the
            // tails compare unalike, the medians barely.
            lines.push(format!("runs: each frame the fastest of {} (new) and {} (base)", self.runs.0, self.runs.1));
        }
        let c = &self.calibration;
        lines.push(format!(
            "calibration: base {:.3} ms (robust CV {:.1}%, CV {:.1}%), new {:.3} ms (robust CV {:.1}%, CV {:.1}%, shift {}); limits: robust CV {:.0}%, shift ±{:.0}%{}",
            c.base_median_ms,
            100.0 * c.base_cv,
            100.0 * c.base_plain_cv,
            c.new_median_ms,
            100.0 * c.new_cv,
            100.0 * c.new_plain_cv,
            signed_percent(c.shift),
            100.0 * c.max_cv,
            100.0 * c.max_shift,
            if c.too_noisy { format!(": {}, times not judged", c.why()) } else { String::new() }
        ));
        lines
    }

    fn counter_lines(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "counters: {} compared, {}{}",
            self.counters_compared,
            if self.counters_identical { "identical in every frame".to_owned() } else { format!("{} changed beyond {:.0}%", self.counter_changes.len(), 100.0 * COUNTER_TOLERANCE) },
            if self.counters_advisory { " (advisory)" } else { "" }
        )];
        for c in &self.counter_changes {
            lines.push(format!(
                "{} {}: {} → {} ({}): {}",
                c.pass,
                c.counter,
                c.base,
                c.new,
                c.change.map_or("new".to_owned(), signed_percent),
                if c.verdict == Verdict::Slower { "more work" } else { "less work" }
            ));
        }
        lines
    }

    /// The table `sylva bench compare` prints.
    pub fn text(&self) -> String {
        let mut s = self.header_lines().join("\n");
        s.push_str(&format!("\n{:<18} {:>10} {:>10} {:>9}  {:<18} {}\n", "pass", "base (cu)", "new (cu)", "change", "interval", "verdict"));
        for r in &self.rows {
            let interval = format!("[{}, {}]", signed_percent(r.interval[0]), signed_percent(r.interval[1]));
            s.push_str(&format!("{:<18} {:>10.3} {:>10.3} {:>9}  {:<18} {}\n", row_name(r), r.base_cu, r.new_cu, signed_percent(r.change), interval, self.verdict_text(r)));
        }
        if self.rows.iter().any(|r| r.amortised) {
            s.push_str("(mean): a pass only some frames run, compared by its mean per frame (0 where it did not run)\n");
        }
        for line in self.counter_lines() {
            s.push_str(&format!("{line}\n"));
        }
        s.push_str(&format!("result: {}", self.outcome_text()));
        s
    }

    /// The same as a markdown table, for CI summaries.
    pub fn markdown(&self) -> String {
        let mut s = format!("### sylva bench: {}\n\n", self.outcome_text());
        for line in self.header_lines() {
            s.push_str(&format!("- {line}\n"));
        }
        s.push_str("\n| pass | base (cu) | new (cu) | base (ms) | new (ms) | change | interval | verdict |\n|---|---:|---:|---:|---:|---:|---|---|\n");
        for r in &self.rows {
            s.push_str(&format!(
                "| {} | {:.3} | {:.3} | {:.2} | {:.2} | {} | {} … {} | {} |\n",
                row_name(r),
                r.base_cu,
                r.new_cu,
                r.base_ms,
                r.new_ms,
                signed_percent(r.change),
                signed_percent(r.interval[0]),
                signed_percent(r.interval[1]),
                self.verdict_text(r)
            ));
        }
        s.push('\n');
        for (k, line) in self.counter_lines().into_iter().enumerate() {
            s.push_str(&if k == 0 { format!("{line}\n\n") } else { format!("- {line}\n") });
        }
        s
    }
}

/// A row's name, marked "(mean)" when it compares means per frame.
fn row_name(r: &super::compare::TimeRow) -> String {
    if r.amortised { format!("{} (mean)", r.name) } else { r.name.clone() }
}
