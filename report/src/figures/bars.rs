//! Bar figures: D_LG by verdict group, and the regret ratios on a log₂ axis.

use super::colors::*;
use crate::fmt::{self, NA, num};
use crate::svg::{Anchor, Frame, Scale, Svg, nice_range};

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
    svg.title(17.0, title);
    svg.text(w / 2.0, 34.0, subtitle, 11.0, Anchor::Middle, "");
    let mut hi: f64 = 0.0;
    for g in groups {
        for &v in g.values {
            if v.is_finite() {
                hi = hi.max(v);
            }
        }
        let (m, s) = (fmt::mean(g.values), fmt::sem(g.values));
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
        let (m, s) = (fmt::mean(g.values), fmt::sem(g.values));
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
    svg.title(17.0, title);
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

#[cfg(test)]
mod tests {
    use super::*;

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
