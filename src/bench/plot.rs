//! The comparison's plot, as SVG: one panel per time row, the per-frame normalised times of
//! the baseline (grey) and the new run (blue) against the frame number, with a red marker and
//! label on each row that regressed.

use super::compare::{Comparison, Verdict};
use super::BenchReport;
use std::fmt::Write;

const WIDTH: f64 = 760.0;
const PANEL_H: f64 = 120.0;
const LEFT: f64 = 50.0;
const RIGHT: f64 = 180.0;
const TOP: f64 = 30.0;
const GAP: f64 = 36.0;

/// One run's (frame, cu) points of `row`.
fn series(report: &BenchReport, row: &str) -> Vec<(f64, f64)> {
    report.frames.iter().filter_map(|f| f.normalised.get(row).map(|&v| (f.index as f64, v))).collect()
}

fn polyline(points: &[(f64, f64)], x: impl Fn(f64) -> f64, y: impl Fn(f64) -> f64, colour: &str, dash: &str) -> String {
    let mut d = String::new();
    for (k, (fx, fy)) in points.iter().enumerate() {
        let _ = write!(d, "{}{:.1},{:.1}", if k == 0 { "" } else { " " }, x(*fx), y(*fy));
    }
    format!(r#"<polyline fill="none" stroke="{colour}" stroke-width="1.2"{dash} points="{d}"/>"#)
}

/// The SVG document for `cmp`, drawn from the runs it compared.
pub fn svg(cmp: &Comparison, new: &BenchReport, base: &BenchReport) -> String {
    let rows = &cmp.rows;
    let height = TOP + 14.0 + rows.len() as f64 * (PANEL_H + GAP);
    let mut s = String::new();
    let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" font-family="sans-serif" font-size="11">"#);
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r##"<text x="{LEFT}" y="18" font-size="13">per-frame time in calibration units: baseline <tspan fill="#888888">grey, dashed</tspan>, new <tspan fill="#1f5fbf">blue</tspan></text>"##
    );
    let all: Vec<f64> = new.frames.iter().chain(&base.frames).map(|f| f.index as f64).collect();
    let (x0, x1) = (all.iter().copied().fold(f64::MAX, f64::min), all.iter().copied().fold(f64::MIN, f64::max).max(1.0));
    let plot_w = WIDTH - LEFT - RIGHT;
    let x = |f: f64| LEFT + (f - x0) / (x1 - x0).max(1.0) * plot_w;
    for (k, row) in rows.iter().enumerate() {
        let top = TOP + 14.0 + k as f64 * (PANEL_H + GAP);
        let (b, n) = (series(base, &row.name), series(new, &row.name));
        let y_max = b.iter().chain(&n).map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.1;
        let y = |v: f64| top + PANEL_H - v / y_max * PANEL_H;
        let _ = writeln!(s, r##"<rect x="{LEFT}" y="{top}" width="{plot_w}" height="{PANEL_H}" fill="none" stroke="#cccccc"/>"##);
        let _ = writeln!(s, r#"<text x="{}" y="{}" text-anchor="end">{:.2}</text>"#, LEFT - 4.0, top + 10.0, y_max);
        let _ = writeln!(s, r#"<text x="{}" y="{}" text-anchor="end">0</text>"#, LEFT - 4.0, top + PANEL_H);
        let _ = writeln!(s, r#"<text x="{LEFT}" y="{}" font-weight="bold">{}</text>"#, top - 5.0, row.name);
        let _ = writeln!(s, r##"<text x="{LEFT}" y="{}" fill="#666666">frame {x0:.0}</text>"##, top + PANEL_H + 13.0);
        let _ = writeln!(s, r##"<text x="{}" y="{}" text-anchor="end" fill="#666666">frame {x1:.0}</text>"##, LEFT + plot_w, top + PANEL_H + 13.0);
        let _ = writeln!(s, "{}", polyline(&b, x, y, "#888888", r#" stroke-dasharray="4 3""#));
        let _ = writeln!(s, "{}", polyline(&n, x, y, "#1f5fbf", ""));
        let label = format!("{} {:+.1}%", row.verdict.word(), 100.0 * row.change);
        let regressed = row.verdict == Verdict::Slower && !cmp.times_advisory;
        let colour = if regressed { "#d7301f" } else { "#333333" };
        let lx = LEFT + plot_w + 10.0;
        if regressed {
            // The marker: a red triangle at the new run's median, beside the panel.
            let my = y(row.new_cu);
            let _ = writeln!(s, r#"<path d="M{:.1},{:.1} l10,-6 l0,12 z" fill="{colour}"/>"#, lx, my);
            let _ = writeln!(s, r#"<line x1="{LEFT}" y1="{my:.1}" x2="{lx:.1}" y2="{my:.1}" stroke="{colour}" stroke-dasharray="2 2"/>"#);
        }
        let _ = writeln!(s, r#"<text x="{}" y="{}" fill="{colour}">{label}</text>"#, lx + 14.0, top + PANEL_H / 2.0 + 4.0);
    }
    s.push_str("</svg>\n");
    s
}
