//! Exploration grids: the (state, action) pairs each agent met in training.

use indoor_core::analysis::Grid;

use super::colors::*;
use crate::fmt::num;
use crate::png;
use crate::svg::{Anchor, Scale, Svg, nice_ticks, tick_label};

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
}
