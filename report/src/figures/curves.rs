//! Learning-curve panels: mean return per block of each agent, with SEM bands.

use indoor_core::stats::MeanSem;

use super::colors::*;
use crate::svg::{Anchor, Frame, RelPath, Svg, nice_range, tenths, to_tenths};

/// One line of a learning-curve panel.
pub struct Series<'a> {
    pub role: Role,
    /// Which target of the panel (0 = the first, drawn solid; 1 dashed with ×; ...).
    pub style: usize,
    /// The target's label in the legend, e.g. "σ = 0.5".
    pub label: String,
    pub curve: &'a [MeanSem],
}

const DASHES: [&str; 4] = ["", "6 3", "1.5 3", "8 3 2 3"];

fn dash(style: usize) -> &'static str {
    DASHES[style % DASHES.len()]
}

/// Markers at `points`: none for style 0, × for 1, ○ for 2, □ for 3 and beyond. All of a
/// series' markers are one path (at a tenth of a pixel): an element per marker, with its
/// style, was a sixth of a large report's curves.
fn markers(svg: &mut Svg, style: usize, points: &[(f64, f64)], color: &str) {
    let mut d = String::new();
    for &(x, y) in points {
        let (x, y) = (to_tenths(x), to_tenths(y));
        let at = |dx: i64, dy: i64| format!("M{} {}", tenths(x + dx), tenths(y + dy));
        match style % 4 {
            0 => {}
            1 => d.push_str(&format!("{}l6 6m0-6l-6 6", at(-30, -30))),
            2 => d.push_str(&format!(
                "{}a2.8 2.8 0 1 0 5.6 0a2.8 2.8 0 1 0-5.6 0",
                at(-28, 0)
            )),
            _ => d.push_str(&format!("{}h5v5h-5z", at(-25, -25))),
        }
    }
    let style = match style % 4 {
        1 => format!(r#"stroke="{color}" stroke-width="1.4" fill="none""#),
        2 => format!(r##"stroke="{color}" stroke-width="1.2" fill="#fff""##),
        _ => format!(r##"stroke="{color}" stroke-width="1.2" fill="#fff""##),
    };
    svg.path(&d, &style);
}

/// A learning-curve panel: mean score against training episodes, with SEM bands. Points
/// with an undefined mean are left out (the line breaks); an undefined SEM (one seed) has no
/// band.
pub fn curves_panel(
    title: &str,
    series: &[Series],
    episodes_per_block: usize,
    width: f64,
) -> String {
    let (w, plot_h) = (width, 230.0);
    let legend_rows = series.len().div_ceil(2);
    let (left, right, top) = (64.0, w - 14.0, 30.0);
    let bottom = top + plot_h;
    let h = bottom + 44.0 + legend_rows as f64 * 17.0 + 6.0;
    let mut svg = Svg::new(w, h);
    svg.title(18.0, title);

    let blocks = series.iter().map(|s| s.curve.len()).max().unwrap_or(0);
    let x_of = |i: usize| ((i + 1) * episodes_per_block) as f64;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for b in s.curve {
            if b.mean.is_finite() {
                let e = if b.sem.is_finite() { b.sem } else { 0.0 };
                lo = lo.min(b.mean - e);
                hi = hi.max(b.mean + e);
            }
        }
    }
    if blocks == 0 || !lo.is_finite() {
        svg.rect(
            left,
            top,
            right - left,
            plot_h,
            r##"fill="#fafafa" stroke="#999""##,
        );
        svg.text(
            (left + right) / 2.0,
            top + plot_h / 2.0,
            "no results yet",
            13.0,
            Anchor::Middle,
            r##"fill="#777""##,
        );
        return svg.finish(title);
    }
    let (y0, y1) = nice_range(lo, hi, 5);
    let f = Frame::draw(
        &mut svg,
        (left, top, right, bottom),
        (0.0, x_of(blocks - 1)),
        (y0, y1),
        "training episodes",
        "mean test score",
    );
    // Bands first, then lines on top. A band is drawn in tenths of a pixel, relative from
    // point to point (`scale(.1)`), which is a third of the bytes of absolute pixels.
    for s in series {
        let mut band = RelPath::default();
        for run in finite_runs(s.curve, true) {
            let point = |i: usize, y: f64| (to_tenths(f.x.map(x_of(i))), to_tenths(f.y.map(y)));
            let mut pts: Vec<(i64, i64)> = run
                .iter()
                .map(|&i| point(i, s.curve[i].mean + s.curve[i].sem))
                .collect();
            pts.extend(
                run.iter()
                    .rev()
                    .map(|&i| point(i, s.curve[i].mean - s.curve[i].sem)),
            );
            band.polygon(&pts);
        }
        svg.path(
            &band.d,
            &format!(
                r#"transform="scale(.1)" fill="{}" fill-opacity="0.16" stroke="none""#,
                s.role.color()
            ),
        );
    }
    let every = (blocks / 12).max(1);
    for s in series {
        let color = s.role.color();
        // The line in tenths of a pixel, relative from point to point, like the bands; its
        // stroke width and dashes are in those units too.
        let dashes: Vec<String> = dash(s.style)
            .split_whitespace()
            .map(|d| format!("{}", d.parse::<f64>().unwrap_or(0.0) * 10.0))
            .collect();
        let dash_attr = if dashes.is_empty() {
            String::new()
        } else {
            format!(r#" stroke-dasharray="{}""#, dashes.join(" "))
        };
        let mut line = RelPath::default();
        for run in finite_runs(s.curve, false) {
            let pts: Vec<(f64, f64)> = run
                .iter()
                .map(|&i| (f.x.map(x_of(i)), f.y.map(s.curve[i].mean)))
                .collect();
            if pts.len() == 1 {
                svg.circle(pts[0].0, pts[0].1, 2.0, &format!(r#"fill="{color}""#), None);
            }
            let tenth: Vec<(i64, i64)> = pts
                .iter()
                .map(|&(x, y)| (to_tenths(x), to_tenths(y)))
                .collect();
            line.line(&tenth);
            let marked: Vec<(f64, f64)> = run
                .iter()
                .enumerate()
                .filter(|&(k, &i)| i % every == every - 1 || k + 1 == run.len())
                .map(|(k, _)| pts[k])
                .collect();
            markers(&mut svg, s.style, &marked, color);
        }
        svg.path(
            &line.d,
            &format!(
                r#"class="curve" transform="scale(.1)" fill="none" stroke="{color}" stroke-width="18"{dash_attr}"#
            ),
        );
    }
    // Legend: two entries per row under the x-axis title.
    let ly = bottom + 52.0;
    for (k, s) in series.iter().enumerate() {
        let (col, row) = (k % 2, k / 2);
        let x = left + col as f64 * ((right - left) / 2.0);
        let y = ly + row as f64 * 17.0;
        let color = s.role.color();
        let dash_attr = match dash(s.style) {
            "" => String::new(),
            d => format!(r#" stroke-dasharray="{d}""#),
        };
        svg.line(
            x,
            y - 4.0,
            x + 28.0,
            y - 4.0,
            &format!(r#"stroke="{color}" stroke-width="2"{dash_attr}"#),
        );
        markers(&mut svg, s.style, &[(x + 14.0, y - 4.0)], color);
        let label = if s.label.is_empty() {
            s.role.name().to_string()
        } else {
            format!("{} · {}", s.role.name(), s.label)
        };
        svg.text(x + 34.0, y, &label, 11.0, Anchor::Start, "");
    }
    svg.finish(title)
}

/// Runs of consecutive indices whose mean (and, for `need_sem`, SEM) are finite.
fn finite_runs(curve: &[MeanSem], need_sem: bool) -> Vec<Vec<usize>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (i, b) in curve.iter().enumerate() {
        if b.mean.is_finite() && (!need_sem || b.sem.is_finite()) {
            cur.push(i);
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}
