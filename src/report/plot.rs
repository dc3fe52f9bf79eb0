//! The error-against-time plot of a report, as SVG: one panel per species, a dot per setting
//! coloured by mode, each mode's default ringed, and the Pareto front drawn through.

use super::Report;
use std::fmt::Write;

const PANEL_W: f64 = 560.0;
const PANEL_H: f64 = 380.0;
const MARGIN: f64 = 60.0;

fn colour(mode: &str) -> &'static str {
    match mode {
        "billboard" => "#999999",
        "iterative" => "#2b7bba",
        "raycast" => "#d7301f",
        "hybrid" => "#1a9850",
        _ => "#000000",
    }
}

/// Rounds `v` up to 1, 2 or 5 × a power of ten.
fn nice_ceiling(v: f64) -> f64 {
    if v <= 0.0 || !v.is_finite() {
        return 1.0;
    }
    let p = 10f64.powf(v.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|&x| x >= v).unwrap_or(10.0 * p)
}

/// The SVG document.
pub fn svg(report: &Report) -> String {
    let mut species: Vec<&str> = report.rows.iter().map(|r| r.species.as_str()).collect();
    species.dedup();
    let width = PANEL_W * species.len().max(1) as f64;
    let mut s = String::new();
    let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{PANEL_H}" font-family="sans-serif" font-size="12">"#);
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (k, name) in species.iter().enumerate() {
        let rows: Vec<_> = report.rows.iter().filter(|r| r.species == *name && r.mode != "geometry").collect();
        let x_max = nice_ceiling(rows.iter().map(|r| r.ms).fold(0.0, f64::max) * 1.05);
        let y_max = nice_ceiling(rows.iter().map(|r| r.rmse).fold(0.0, f64::max) * 1.05);
        let ox = k as f64 * PANEL_W;
        let (x0, y0, x1, y1) = (ox + MARGIN, PANEL_H - MARGIN, ox + PANEL_W - 20.0, 40.0);
        let px = |ms: f64| x0 + (x1 - x0) * ms / x_max;
        let py = |e: f64| y0 - (y0 - y1) * e / y_max;
        let _ = writeln!(s, r#"<text x="{}" y="22" font-size="14" font-weight="bold">{name}: colour RMSE against GPU time</text>"#, ox + MARGIN);
        let _ = writeln!(s, r#"<line x1="{x0}" y1="{y0}" x2="{x1}" y2="{y0}" stroke="black"/><line x1="{x0}" y1="{y0}" x2="{x0}" y2="{y1}" stroke="black"/>"#);
        for t in 0..=5 {
            let (vx, vy) = (x_max * f64::from(t) / 5.0, y_max * f64::from(t) / 5.0);
            let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{vx:.2}</text>"#, px(vx), y0 + 16.0);
            let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{vy:.1}</text>"#, x0 - 6.0, py(vy) + 4.0);
            let _ = writeln!(s, r##"<line x1="{x0}" y1="{:.1}" x2="{x1}" y2="{:.1}" stroke="#eeeeee"/>"##, py(vy), py(vy));
        }
        let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">GPU time per frame (ms)</text>"#, (x0 + x1) / 2.0, PANEL_H - 20.0);
        let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" transform="rotate(-90 {:.1} {:.1})">RMSE (8-bit levels)</text>"#, ox + 16.0, (y0 + y1) / 2.0, ox + 16.0, (y0 + y1) / 2.0);
        let mut front: Vec<_> = rows.iter().filter(|r| r.pareto).collect();
        front.sort_by(|a, b| a.ms.total_cmp(&b.ms));
        let points: Vec<String> = front.iter().map(|r| format!("{:.1},{:.1}", px(r.ms), py(r.rmse))).collect();
        let _ = writeln!(s, r#"<polyline points="{}" fill="none" stroke="black" stroke-dasharray="4 3"/>"#, points.join(" "));
        for r in &rows {
            let (cx, cy) = (px(r.ms), py(r.rmse));
            let _ = writeln!(s, r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="4" fill="{}"/>"#, colour(r.mode));
            if r.default {
                let _ = writeln!(s, r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="8" fill="none" stroke="{}" stroke-width="2"/>"#, colour(r.mode));
            }
        }
        for (i, mode) in ["billboard", "iterative", "raycast", "hybrid"].iter().enumerate() {
            let (lx, ly) = (x1 - 130.0, y1 + 10.0 + 16.0 * i as f64);
            let _ = writeln!(s, r#"<circle cx="{lx}" cy="{ly}" r="4" fill="{}"/><text x="{}" y="{}">{mode}</text>"#, colour(mode), lx + 10.0, ly + 4.0);
        }
        let _ = writeln!(s, r#"<text x="{}" y="{}">ringed: default; dashed: Pareto front</text>"#, x1 - 230.0, y1 + 80.0);
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ceilings() {
        assert_eq!(nice_ceiling(0.7), 1.0);
        assert_eq!(nice_ceiling(1.3), 2.0);
        assert_eq!(nice_ceiling(37.0), 50.0);
        assert_eq!(nice_ceiling(0.0), 1.0);
        assert_eq!(nice_ceiling(f64::NAN), 1.0);
    }
}
