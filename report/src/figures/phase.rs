//! Phase diagrams: G − L at the final block against σ, one line per layout and dynamics.

use indoor_core::stats::Verdict;

use super::colors::*;
use crate::fmt::num;
use crate::svg::{Anchor, Frame, Svg, nice_range};

/// One σ of a phase-diagram line: G − L at the final block with its 95 % bootstrap CI.
pub struct PhasePoint {
    pub sigma: f64,
    pub gap: f64,
    pub lower: f64,
    pub upper: f64,
    pub verdict: Verdict,
}

/// One line of a phase diagram (a layout and dynamics), drawn in its own colour.
pub struct PhaseLine {
    pub label: String,
    pub points: Vec<PhasePoint>,
}

/// Colours of the lines of a phase diagram (colour-blind safe, Okabe–Ito).
const LINE_COLORS: [&str; 7] = [
    "#0072b2", "#e69f00", "#009e73", "#cc79a7", "#56b4e9", "#d55e00", "#000000",
];

/// G − L at the final block against σ, one line per (layout, dynamics), with 95 % CI bars:
/// where the line is above 0 with its bar, G wins (the Indoor-Training Effect); filled markers
/// are significant verdicts (red G > L, green L > G), hollow ones are not.
pub fn phase_diagram(lines: &[PhaseLine], title: &str) -> String {
    let (w, h) = (560.0, 360.0);
    let legend_rows = lines.len().div_ceil(3);
    let (left, right, top, bottom) = (72.0, w - 16.0, 34.0, h - 56.0);
    let mut svg = Svg::new(w, h + legend_rows as f64 * 16.0);
    svg.title(18.0, title);
    let finite = |x: f64| x.is_finite();
    let (mut x1, mut y0, mut y1) = (0.0f64, 0.0f64, 0.0f64);
    for p in lines.iter().flat_map(|l| &l.points) {
        x1 = x1.max(p.sigma);
        for v in [p.gap, p.lower, p.upper].into_iter().filter(|v| finite(*v)) {
            y0 = y0.min(v);
            y1 = y1.max(v);
        }
    }
    let (y0, y1) = nice_range(y0, if y1 > y0 { y1 } else { y0 + 1.0 }, 5);
    let f = Frame::draw(
        &mut svg,
        (left, top, right, bottom),
        (0.0, if x1 > 0.0 { x1 } else { 1.0 }),
        (y0, y1),
        "noise level σ of the target",
        "G − L, final block (95 % CI)",
    );
    svg.line(
        left,
        f.y.map(0.0),
        right,
        f.y.map(0.0),
        r##"stroke="#888" stroke-dasharray="3 3""##,
    );
    for (k, line) in lines.iter().enumerate() {
        let color = LINE_COLORS[k % LINE_COLORS.len()];
        let pts: Vec<(f64, f64)> = line
            .points
            .iter()
            .filter(|p| finite(p.gap))
            .map(|p| (f.x.map(p.sigma), f.y.map(p.gap)))
            .collect();
        svg.polyline(&pts, &format!(r#"stroke="{color}" stroke-width="1.6""#));
        for p in line.points.iter().filter(|p| finite(p.gap)) {
            let x = f.x.map(p.sigma);
            if finite(p.lower) && finite(p.upper) {
                svg.line(
                    x,
                    f.y.map(p.lower),
                    x,
                    f.y.map(p.upper),
                    &format!(r#"stroke="{color}" stroke-width="1""#),
                );
            }
            let fill = match p.verdict {
                Verdict::GBetter => G_COLOR,
                Verdict::LBetter => L_COLOR,
                _ => "#fff",
            };
            let tip = format!(
                "{}, σ = {}: G − L = {} [{}, {}]",
                line.label,
                num(p.sigma, 3),
                num(p.gap, 3),
                num(p.lower, 3),
                num(p.upper, 3)
            );
            svg.circle(
                x,
                f.y.map(p.gap),
                3.2,
                &format!(r#"fill="{fill}" stroke="{color}" stroke-width="1.4""#),
                Some(&tip),
            );
        }
        let (col, row) = (k % 3, k / 3);
        let lx = left - 40.0 + col as f64 * 170.0;
        let ly = h + row as f64 * 16.0 - 8.0;
        svg.line(
            lx,
            ly - 4.0,
            lx + 22.0,
            ly - 4.0,
            &format!(r#"stroke="{color}" stroke-width="2""#),
        );
        svg.text(lx + 27.0, ly, &line.label, 11.0, Anchor::Start, "");
    }
    svg.finish(title)
}
