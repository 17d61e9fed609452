//! D_LG against the final reward gap, one point per cell.

use indoor_core::stats::Verdict;

use super::colors::*;
use crate::svg::{Anchor, Frame, Svg, nice_range};

/// One cell in the D_LG versus reward-gap scatter.
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub verdict: Verdict,
    pub label: String,
}

/// D_LG (x) against R_G - R_L (y) for the cells of one game, coloured by verdict.
pub fn scatter(points: &[Point], title: &str, subtitle: &str) -> String {
    let (w, h) = (440.0, 330.0);
    let (left, right, top, bottom) = (70.0, w - 16.0, 46.0, h - 66.0);
    let mut svg = Svg::new(w, h);
    svg.title(17.0, title);
    svg.text(w / 2.0, 34.0, subtitle, 11.0, Anchor::Middle, "");
    let finite: Vec<&Point> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &finite {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    // 4 % of room around the points, so that none sits on the frame (D_LG starts at 0).
    let pad = |lo: f64, hi: f64| {
        let d = if hi > lo { (hi - lo) * 0.04 } else { 0.0 };
        (lo - d, hi + d)
    };
    let (_, x1) = pad(x0.min(0.0), x1);
    let (y0, y1) = pad(y0.min(0.0), y1.max(0.0));
    let (x0, x1) = nice_range(x0.min(0.0), x1, 5);
    let (y0, y1) = nice_range(y0, y1, 5);
    let f = Frame::draw(
        &mut svg,
        (left, top, right, bottom),
        (x0, x1),
        (y0, y1),
        "D_LG (%)",
        "R_G - R_L (final mean score)",
    );
    svg.line(
        left,
        f.y.map(0.0),
        right,
        f.y.map(0.0),
        r##"stroke="#888" stroke-dasharray="3 3""##,
    );
    for p in &finite {
        let style = match p.verdict {
            Verdict::GBetter => format!(r#"fill="{G_COLOR}" stroke="{G_COLOR}""#),
            Verdict::LBetter => format!(r#"fill="{L_COLOR}" stroke="{L_COLOR}""#),
            Verdict::NoDifference => r##"fill="#fff" stroke="#555" stroke-width="1.2""##.into(),
            Verdict::Undetermined => r##"fill="#ddd" stroke="#aaa""##.into(),
        };
        svg.circle(f.x.map(p.x), f.y.map(p.y), 4.0, &style, Some(&p.label));
    }
    let ly = bottom + 54.0;
    let mut lx = left - 40.0;
    for (label, style) in [
        ("G > L", format!(r#"fill="{G_COLOR}" stroke="{G_COLOR}""#)),
        ("L > G", format!(r#"fill="{L_COLOR}" stroke="{L_COLOR}""#)),
        (
            "no difference",
            r##"fill="#fff" stroke="#555" stroke-width="1.2""##.into(),
        ),
        ("undetermined", r##"fill="#ddd" stroke="#aaa""##.into()),
    ] {
        svg.circle(lx + 4.0, ly - 4.0, 4.0, &style, None);
        svg.text(lx + 12.0, ly, label, 11.0, Anchor::Start, "");
        lx += if label.len() > 6 { 100.0 } else { 62.0 };
    }
    svg.finish(title)
}
