//! The report's figures as inline SVG: learning-curve panels, exploration grids, D_LG by
//! verdict, regret ratios, and D_LG against the final reward gap.

use indoor_core::analysis::Grid;
use indoor_core::stats::{MeanSem, Verdict};

use super::fmt::{NA, num};
use super::png;
use super::svg::{
    Anchor, Frame, RelPath, Scale, Svg, nice_range, nice_ticks, tenths, tick_label, to_tenths,
};

/// The colours of the two agents, as in the paper: L green, G red.
pub const L_COLOR: &str = "#1a9641";
pub const G_COLOR: &str = "#d7191c";
/// Exploration grid: pairs met by both agents.
pub const BOTH_COLOR: &str = "#a0a0a0";
/// D_LG bars (the paper's colours): cells with G > L grey, the others brown.
pub const GROUP_G_COLOR: &str = "#8c8c8c";
pub const GROUP_OTHER_COLOR: &str = "#a6611a";

/// Which agent a curve belongs to.
#[derive(Clone, Copy, PartialEq)]
pub enum Role {
    L,
    G,
}

impl Role {
    pub fn color(self) -> &'static str {
        match self {
            Role::L => L_COLOR,
            Role::G => G_COLOR,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Role::L => "L",
            Role::G => "G",
        }
    }
}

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
    svg.text(
        w / 2.0,
        18.0,
        title,
        13.0,
        Anchor::Middle,
        r#"font-weight="bold""#,
    );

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

/// The exploration grid of one seed: target states on x, actions on y; a cell is grey when
/// both agents met the pair, green when only L did, red when only G did, white when neither
/// (or when the action does not exist in that state).
pub fn exploration_grid(grid: &Grid, title: &str) -> String {
    let n_actions = grid.n_actions.max(1);
    let (w, left, right, top, row_h) = (900.0, 78.0, 886.0, 26.0, 22.0);
    let bottom = top + row_h * n_actions as f64;
    let h = bottom + 58.0;
    let mut svg = Svg::new(w, h);
    svg.text(
        left,
        17.0,
        title,
        12.0,
        Anchor::Start,
        r#"font-weight="bold""#,
    );
    let n_states = grid.n_states.max(1);
    let x = Scale::new(0.0, n_states as f64, left, right);
    svg.rect(
        left,
        top,
        right - left,
        bottom - top,
        r##"fill="#fff" stroke="none""##,
    );
    let mut rows: Vec<Vec<u8>> = vec![vec![0; n_states]; n_actions];
    for &(s, a, code) in &grid.cells {
        if let Some(row) = rows.get_mut(a as usize)
            && let Some(cell) = row.get_mut(s as usize)
        {
            *cell = code;
        }
    }
    // A column is at least 2 px wide: thinner stripes of alternating colours would blend
    // on screen (grey and green read as a lighter green). When a column holds several
    // states, its cell is split vertically in proportion: both (grey) at the bottom, only
    // L (green) above, only G (red) above that, the rest (neither) white.
    let columns = columns_of(n_states, right - left);
    // The cells are an image at twice the page's resolution (sharp on a high-density screen;
    // on others the browser averages pairs of pixels, as it would anti-alias rectangles):
    // a large MDP's grid is thousands of rectangles, tens of kilobytes as paths, a few as a
    // PNG. Per action row, each column is split at the nearest image pixel.
    const SCALE: f64 = 2.0;
    let px = |v: f64| (v * SCALE).round() as usize;
    let cell_h = px(row_h);
    let mut img = png::Indexed::new(px(right - left), cell_h * n_actions);
    for (a, row) in rows.iter().enumerate() {
        let bottom_px = (a + 1) * cell_h;
        for &(s0, s1) in &columns {
            let mut n = [0usize; 3];
            for &code in &row[s0..s1] {
                if (1..=3).contains(&code) {
                    n[code as usize - 1] += 1;
                }
            }
            let (x0, x1) = (px(x.map(s0 as f64) - left), px(x.map(s1 as f64) - left));
            // Cumulative heights, rounded once each, so the colours stack without gaps.
            let mut below = 0usize;
            let mut cum = 0usize;
            for (k, &count) in n.iter().enumerate() {
                cum += count;
                let top = (cum as f64 / (s1 - s0) as f64 * cell_h as f64).round() as usize;
                if top > below {
                    img.fill((x0, x1), (bottom_px - top, bottom_px - below), k as u8 + 1);
                }
                below = top;
            }
        }
    }
    let palette = [
        [255, 255, 255],
        png::rgb(BOTH_COLOR),
        png::rgb(L_COLOR),
        png::rgb(G_COLOR),
    ];
    svg.image(
        left,
        top,
        right - left,
        bottom - top,
        &format!("data:image/png;base64,{}", png::base64(&img.png(&palette))),
    );
    // Lines between the actions, as in the paper, and the action names.
    for a in 0..=n_actions {
        let y = top + a as f64 * row_h;
        svg.line(left, y, right, y, r##"stroke="#000" stroke-width="1""##);
    }
    svg.line(left, top, left, bottom, r##"stroke="#000""##);
    svg.line(right, top, right, bottom, r##"stroke="#000""##);
    for a in 0..n_actions {
        let name = grid.action_names.get(a).map_or("?", |s| s.as_str());
        svg.text(
            left - 6.0,
            top + (a as f64 + 0.5) * row_h + 4.0,
            name,
            11.0,
            Anchor::End,
            "",
        );
    }
    for t in nice_ticks(0.0, n_states as f64, 8) {
        let px = x.map(t);
        svg.line(px, bottom, px, bottom + 4.0, r##"stroke="#666""##);
        svg.text(px, bottom + 15.0, &tick_label(t), 10.0, Anchor::Middle, "");
    }
    svg.text(
        (left + right) / 2.0,
        bottom + 29.0,
        &if columns.len() < n_states {
            format!(
                "target state index (0 … {}); one column = {} states, split in proportion",
                n_states - 1,
                num(n_states as f64 / columns.len() as f64, 2)
            )
        } else {
            format!("target state index (0 … {})", n_states - 1)
        },
        11.0,
        Anchor::Middle,
        "",
    );
    svg.legend(
        left,
        bottom + 48.0,
        &[
            ("both", BOTH_COLOR),
            ("only L", L_COLOR),
            ("only G", G_COLOR),
            ("neither (or no such action)", "#fff"),
        ],
        11.0,
        7.0,
    );
    svg.finish(title)
}

/// The state ranges [s0, s1) of the grid's columns: one state per column when each gets at
/// least 2 px, else as many columns of about equal size as fit.
fn columns_of(n_states: usize, width: f64) -> Vec<(usize, usize)> {
    let max = ((width / 2.0).floor() as usize).max(1);
    let n = n_states.min(max).max(1);
    (0..n)
        .map(|b| (b * n_states / n, (b + 1) * n_states / n))
        .filter(|(s0, s1)| s1 > s0)
        .collect()
}

/// Mean D_LG of two groups of cells, with SEM whiskers and the individual values as dots.
pub struct BarGroup<'a> {
    pub label: String,
    pub values: &'a [f64],
    pub color: &'static str,
}

pub fn d_lg_bars(groups: &[BarGroup], title: &str, subtitle: &str) -> String {
    let (w, h) = (440.0, 320.0);
    let (left, right, top, bottom) = (64.0, w - 20.0, 46.0, h - 46.0);
    let mut svg = Svg::new(w, h);
    svg.text(
        w / 2.0,
        17.0,
        title,
        13.0,
        Anchor::Middle,
        r#"font-weight="bold""#,
    );
    svg.text(w / 2.0, 34.0, subtitle, 11.0, Anchor::Middle, "");
    let mut hi: f64 = 0.0;
    for g in groups {
        for &v in g.values {
            if v.is_finite() {
                hi = hi.max(v);
            }
        }
        let (m, s) = (super::fmt::mean(g.values), super::fmt::sem(g.values));
        if (m + s).is_finite() {
            hi = hi.max(m + s);
        }
    }
    let (_, y1) = nice_range(0.0, if hi > 0.0 { hi } else { 1.0 }, 5);
    let f = Frame::draw(
        &mut svg,
        (left, top, right, bottom),
        (0.0, groups.len().max(1) as f64),
        (0.0, y1),
        "",
        "D_LG (% of pairs met by either)",
    );
    // Cover the numeric x ticks Frame drew: this axis is categorical.
    svg.rect(
        left - 20.0,
        bottom + 1.0,
        right - left + 40.0,
        18.0,
        r##"fill="#fff""##,
    );
    for (k, g) in groups.iter().enumerate() {
        let cx = f.x.map(k as f64 + 0.5);
        let bw = (f.x.map(1.0) - f.x.map(0.0)) * 0.5;
        let (m, s) = (super::fmt::mean(g.values), super::fmt::sem(g.values));
        if m.is_finite() {
            svg.rect_titled(
                cx - bw / 2.0,
                f.y.map(m),
                bw,
                f.y.map(0.0) - f.y.map(m),
                &format!(r#"fill="{}" fill-opacity="0.85""#, g.color),
                &format!(
                    "mean {} ± {} (SEM), n = {}",
                    num(m, 3),
                    num(s, 2),
                    g.values.len()
                ),
            );
            if s.is_finite() {
                let (ya, yb) = (f.y.map(m - s), f.y.map(m + s));
                svg.line(cx, ya, cx, yb, r##"stroke="#000" stroke-width="1.5""##);
                svg.line(
                    cx - 8.0,
                    ya,
                    cx + 8.0,
                    ya,
                    r##"stroke="#000" stroke-width="1.5""##,
                );
                svg.line(
                    cx - 8.0,
                    yb,
                    cx + 8.0,
                    yb,
                    r##"stroke="#000" stroke-width="1.5""##,
                );
            }
        } else {
            svg.text(
                cx,
                bottom - 8.0,
                NA,
                12.0,
                Anchor::Middle,
                r##"fill="#777""##,
            );
        }
        let n = g.values.len();
        for (i, &v) in g.values.iter().enumerate() {
            if v.is_finite() {
                let jitter = if n > 1 {
                    (i as f64 / (n - 1) as f64 - 0.5) * bw * 0.6
                } else {
                    0.0
                };
                svg.circle(
                    cx + jitter,
                    f.y.map(v),
                    2.5,
                    r##"fill="#222" fill-opacity="0.55""##,
                    Some(&num(v, 3)),
                );
            }
        }
        svg.text(
            cx,
            bottom + 16.0,
            &format!("{} (n = {n})", g.label),
            11.0,
            Anchor::Middle,
            "",
        );
        svg.text(
            cx,
            bottom + 31.0,
            &format!("{} ± {}", num(m, 3), num(s, 2)),
            11.0,
            Anchor::Middle,
            r##"fill="#555""##,
        );
    }
    svg.finish(title)
}

/// One bar of the regret-ratio figure.
pub struct RatioBar {
    pub label: String,
    pub ratio: f64,
    pub tooltip: String,
}

/// L regret / G regret per cell on a log₂ axis centred at 1: bars to the right (red) where G
/// came closer to the optimum, to the left (green) where L did.
pub fn regret_bars(bars: &[RatioBar], title: &str) -> String {
    let row_h = 17.0;
    let (w, left, right, top) = (900.0, 380.0, 860.0, 40.0);
    let bottom = top + row_h * bars.len().max(1) as f64;
    let h = bottom + 44.0;
    let mut svg = Svg::new(w, h);
    svg.text(
        w / 2.0,
        17.0,
        title,
        13.0,
        Anchor::Middle,
        r#"font-weight="bold""#,
    );
    for (x, text, anchor) in [
        (left, "← L closer to R*", Anchor::Start),
        (
            (left + right) / 2.0,
            "L regret / G regret (log scale)",
            Anchor::Middle,
        ),
        (right, "G closer to R* →", Anchor::End),
    ] {
        svg.text(x, 33.0, text, 11.0, anchor, r##"fill="#555""##);
    }
    let usable = |r: f64| r.is_finite() && r > 0.0;
    let m = bars
        .iter()
        .filter(|b| usable(b.ratio))
        .map(|b| b.ratio.log2().abs())
        .fold(0.25_f64, f64::max);
    let (_, m) = nice_range(0.0, m, 4);
    let x = Scale::new(-m, m, left, right);
    svg.rect(
        left,
        top,
        right - left,
        bottom - top,
        r##"fill="#fff" stroke="#999""##,
    );
    for r in ratio_ticks(m) {
        let px = x.map(r.log2());
        svg.line(px, top, px, bottom, r##"stroke="#eee""##);
        svg.text(px, bottom + 15.0, &num(r, 2), 10.0, Anchor::Middle, "");
    }
    svg.line(
        x.map(0.0),
        top,
        x.map(0.0),
        bottom,
        r##"stroke="#000" stroke-width="1""##,
    );
    for (k, b) in bars.iter().enumerate() {
        let y = top + k as f64 * row_h;
        svg.text(left - 6.0, y + row_h * 0.7, &b.label, 11.0, Anchor::End, "");
        if usable(b.ratio) {
            let v = b.ratio.log2().clamp(-m, m);
            let (x0, x1) = (x.map(0.0), x.map(v));
            let color = if v >= 0.0 { G_COLOR } else { L_COLOR };
            svg.rect_titled(
                x0.min(x1),
                y + 3.0,
                (x1 - x0).abs().max(1.0),
                row_h - 6.0,
                &format!(r#"fill="{color}" fill-opacity="0.8""#),
                &b.tooltip,
            );
            let (tx, anchor) = if v >= 0.0 {
                (x1 + 4.0, Anchor::Start)
            } else {
                (x1 - 4.0, Anchor::End)
            };
            svg.text(tx, y + row_h * 0.7, &num(b.ratio, 3), 10.0, anchor, "");
        } else {
            svg.text(
                x.map(0.0) + 6.0,
                y + row_h * 0.7,
                &format!("{} ({})", NA, b.tooltip),
                10.0,
                Anchor::Start,
                r##"fill="#777""##,
            );
        }
    }
    svg.finish(title)
}

/// Round ratios r and 1/r for a log₂ axis reaching ±m, spaced at least m/4 apart (in log₂)
/// so that their labels do not collide.
fn ratio_ticks(m: f64) -> Vec<f64> {
    let candidates: [f64; 13] = [
        1.1, 1.25, 1.5, 2.0, 3.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 1024.0,
    ];
    let gap = m / 4.0 - 1e-9;
    let mut up: Vec<f64> = Vec::new();
    // From the largest down, so that the ends of the axis get a label.
    for &r in candidates.iter().rev() {
        let l = r.log2();
        if l > m + 1e-9 || l < gap {
            continue;
        }
        if up.last().is_none_or(|&prev: &f64| prev.log2() - l >= gap) {
            up.push(r);
        }
    }
    up.reverse();
    let mut out: Vec<f64> = up.iter().rev().map(|r| 1.0 / r).collect();
    out.push(1.0);
    out.extend(up);
    out
}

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
    svg.text(
        w / 2.0,
        17.0,
        title,
        13.0,
        Anchor::Middle,
        r#"font-weight="bold""#,
    );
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
    svg.text(
        w / 2.0,
        18.0,
        title,
        13.0,
        Anchor::Middle,
        r#"font-weight="bold""#,
    );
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_columns_cover_every_state_once() {
        for (n, width) in [(1, 808.0), (123, 808.0), (935, 808.0), (20_000, 808.0)] {
            let cols = columns_of(n, width);
            assert_eq!(cols.first().unwrap().0, 0);
            assert_eq!(cols.last().unwrap().1, n);
            assert!(cols.windows(2).all(|w| w[0].1 == w[1].0));
            assert!(cols.len() <= 404);
        }
        assert_eq!(columns_of(123, 808.0).len(), 123);
    }

    #[test]
    fn ratio_ticks_are_symmetric_and_round() {
        assert_eq!(ratio_ticks(0.25), vec![1.0 / 1.1, 1.0, 1.1]);
        assert_eq!(
            ratio_ticks(1.0),
            vec![0.5, 1.0 / 1.5, 0.8, 1.0, 1.25, 1.5, 2.0]
        );
        for m in [0.25, 0.5, 1.0, 1.5, 3.0, 10.0] {
            let t = ratio_ticks(m);
            assert!(t.len() <= 11 && t.contains(&1.0), "{m}: {t:?}");
            for w in t.windows(2) {
                assert!(w[1].log2() - w[0].log2() >= m / 4.0 - 1e-9, "{m}: {t:?}");
            }
        }
    }
}
