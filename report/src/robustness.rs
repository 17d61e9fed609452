//! The robustness map of a sweep with hyper-parameter sets (docs/report.md): per claim, its
//! verdict across the sets (robust, fragile and the keys that flip it, or absent) and, per
//! variant set, a figure of the claim's cells × the sets coloured by verdict, the claim's
//! status under each set above it and the sets' values below.

use std::collections::HashMap;
use std::fmt::Write;

use indoor_core::analysis::Analysis;
use indoor_core::claims::{ClaimRow, RobustnessVerdict, Status};
use indoor_core::plan::{HyperKey, HyperSet, Sweep};
use indoor_core::stats::Verdict;

use super::figures::{G_COLOR, L_COLOR};
use super::fmt::escape;
use super::png;
use super::svg::{Anchor, Svg};

/// Palette of the map's image: what each pixel index shows.
const WHITE: u8 = 0;
const G_BETTER: u8 = 1;
const L_BETTER: u8 = 2;
const NO_DIFFERENCE: u8 = 3;
const UNDETERMINED: u8 = 4;
const HOLDS: u8 = 5;
const PARTLY: u8 = 6;
const FAILS: u8 = 7;
const NO_DATA: u8 = 8;
/// Then the shades of a key's values, lightest (smallest value) first.
const SHADES: [&str; 5] = ["#deebf7", "#9ecae1", "#6baed6", "#3182bd", "#08519c"];
const FIRST_SHADE: u8 = 9;

fn palette() -> Vec<[u8; 3]> {
    let mut p = vec![
        [255, 255, 255],
        png::rgb(G_COLOR),
        png::rgb(L_COLOR),
        png::rgb("#d9d9d9"),
        png::rgb("#f4f4f4"),
        png::rgb("#1b7837"),
        png::rgb("#f1b6da"),
        png::rgb("#762a83"),
        png::rgb("#eeeeee"),
    ];
    p.extend(SHADES.map(png::rgb));
    p
}

fn verdict_code(v: Verdict) -> u8 {
    match v {
        Verdict::GBetter => G_BETTER,
        Verdict::LBetter => L_BETTER,
        Verdict::NoDifference => NO_DIFFERENCE,
        Verdict::Undetermined => UNDETERMINED,
    }
}

fn status_code(s: Status) -> u8 {
    match s {
        Status::Holds => HOLDS,
        Status::Partly => PARTLY,
        Status::Fails => FAILS,
        Status::NoData => NO_DATA,
    }
}

/// The keys the sets vary, each with its distinct values in increasing order.
fn varying_keys(sets: &[HyperSet]) -> Vec<(HyperKey, Vec<f64>)> {
    HyperKey::ALL
        .into_iter()
        .filter_map(|k| {
            let mut values: Vec<f64> = sets.iter().map(|s| s.value(k)).collect();
            values.sort_by(f64::total_cmp);
            values.dedup();
            (values.len() > 1).then_some((k, values))
        })
        .collect()
}

/// The shade of the `rank`-th of `n` values.
fn shade(rank: usize, n: usize) -> u8 {
    let last = SHADES.len() - 1;
    let i = if n <= 1 { last } else { rank * last / (n - 1) };
    FIRST_SHADE + i as u8
}

/// One figure: rows of pixel codes, one code per set.
struct Map<'a> {
    title: String,
    /// The claim's verdict across the sets, in words (a line under the title).
    subtitle: String,
    status: Vec<u8>,
    rows: Vec<(String, Vec<u8>)>,
    keys: &'a [(HyperKey, Vec<f64>)],
    sets: &'a [HyperSet],
    reference: usize,
}

/// The map as an SVG: labels on the left, the strips as one PNG (two image pixels a page
/// pixel: sharp on a high-density screen), the reference set's column framed.
fn map_svg(map: &Map) -> String {
    let n = map.sets.len().max(1);
    let (left, top, row_h, gap) = (330.0, 52.0, 12.0, 6.0);
    // Whole image pixels per set, at most 14 page pixels a column, about 900 in all.
    let col_px = ((1800 / n).clamp(2, 28)) as f64;
    let width = col_px * n as f64 / 2.0;
    let strips = 1 + map.rows.len() + map.keys.len();
    let body_h = row_h * strips as f64 + 2.0 * gap;
    let legend_y = top + body_h + 22.0;
    let mut svg = Svg::new(left + width + 16.0, legend_y + 34.0);
    svg.text(
        4.0,
        16.0,
        &map.title,
        12.0,
        Anchor::Start,
        r#"font-weight="bold""#,
    );
    svg.text(
        4.0,
        31.0,
        &map.subtitle,
        10.5,
        Anchor::Start,
        r##"fill="#444""##,
    );
    let px = |v: f64| (v * 2.0).round() as usize;
    let mut img = png::Indexed::new(px(width), px(body_h));
    let mut y = 0.0;
    let mut labels: Vec<(f64, String)> = Vec::new();
    let mut strip = |img: &mut png::Indexed, y: &mut f64, label: String, codes: &[u8]| {
        for (j, &code) in codes.iter().enumerate() {
            let x0 = j * col_px as usize;
            img.fill((x0, x0 + col_px as usize), (px(*y), px(*y + row_h)), code);
        }
        labels.push((*y, label));
        *y += row_h;
    };
    strip(&mut img, &mut y, "the claim".into(), &map.status);
    y += gap;
    for (label, codes) in &map.rows {
        strip(&mut img, &mut y, label.clone(), codes);
    }
    y += gap;
    for (key, values) in map.keys {
        let codes: Vec<u8> = map
            .sets
            .iter()
            .map(|s| {
                let v = s.value(*key);
                let rank = values.iter().position(|&x| x == v).unwrap_or(0);
                shade(rank, values.len())
            })
            .collect();
        let range = format!(
            "{} {} … {}",
            key.name(),
            values[0],
            values[values.len() - 1]
        );
        strip(&mut img, &mut y, range, &codes);
    }
    svg.image(
        left,
        top,
        width,
        body_h,
        &format!(
            "data:image/png;base64,{}",
            png::base64(&img.png(&palette()))
        ),
    );
    for (y, label) in labels {
        svg.text(left - 6.0, top + y + 9.5, &label, 10.0, Anchor::End, "");
    }
    let x = left + map.reference as f64 * col_px / 2.0;
    svg.rect(
        x - 1.0,
        top - 3.0,
        col_px / 2.0 + 2.0,
        body_h + 6.0,
        r##"fill="none" stroke="#000" stroke-width="1.5""##,
    );
    svg.text(
        x + col_px / 4.0,
        top - 6.0,
        "▼ reference",
        9.0,
        Anchor::Middle,
        "",
    );
    svg.legend(
        4.0,
        legend_y,
        &[
            ("cell G > L", G_COLOR),
            ("cell L > G", L_COLOR),
            ("no difference", "#d9d9d9"),
            ("undetermined", "#f4f4f4"),
            ("claim holds", "#1b7837"),
            ("partly", "#f1b6da"),
            ("fails", "#762a83"),
            ("no data", "#eeeeee"),
            ("key value: low → high", SHADES[0]),
        ],
        10.0,
        5.6,
    );
    svg.text(
        4.0,
        legend_y + 20.0,
        "columns: the hyper-parameter sets in the sweep's order (the grid's last key varies fastest)",
        10.0,
        Anchor::Start,
        r##"fill="#555""##,
    );
    svg.finish(&format!("{}: {}", map.title, map.subtitle))
}

fn verdict_badge(v: RobustnessVerdict) -> &'static str {
    match v {
        RobustnessVerdict::Robust => "c-holds",
        RobustnessVerdict::Fragile => "c-partly",
        RobustnessVerdict::Absent => "c-fails",
        RobustnessVerdict::NoData => "c-nodata",
    }
}

/// The index page's robustness section: nothing for a sweep without hyper-parameter sets.
pub fn section(h: &mut String, sweep: &Sweep, analyses: &[Analysis], claims: &[ClaimRow]) {
    let Some(reference) = sweep.reference_hyper_set() else {
        return;
    };
    let sets = &sweep.hyper_sets;
    let keys = varying_keys(sets);
    let _ = writeln!(
        h,
        r#"<h2 id="robustness">Robustness across hyper-parameter sets</h2>
<p class="note">The sweep runs every comparison under {} hyper-parameter sets; each is analysed as a sweep of its own (its cells, its Holm family). The rest of this page shows the reference set <code>{}</code> (the sweep's own <code>[hyper]</code> values, or its first set); <code>summary.csv</code> has every set's cells (column <code>hyper</code>) and <code>robustness.csv</code> every claim's status under every set. A claim is <b>robust</b> when it holds under every set with results, <b>fragile</b> when it holds under some (named: the keys whose change alone flips it, with how many of the pairs of sets that differ in that key alone it flips), <b>absent</b> when it holds under none.</p>"#,
        sets.len(),
        escape(&sets[reference].name)
    );
    if claims.is_empty() {
        h.push_str(
            "<p class=\"note\">The sweep declares no claims: there is no map to draw.</p>\n",
        );
        return;
    }
    h.push_str(
        r#"<div class="scroll"><table class="claims"><tr><th>claim</th><th>states</th><th>variant set</th><th>holds in</th><th>partly in</th><th>verdict across the sets</th></tr>"#,
    );
    for row in claims {
        for r in &row.robustness {
            let _ = writeln!(
                h,
                r##"<tr><td><a href="#map-{id}-{f}"><code>{id}</code></a></td><td><code>{}</code></td><td>{f}</td><td class="n">{} of {}</td><td class="n">{}</td><td><span class="c {}">{}</span> {}</td></tr>"##,
                escape(row.claim.statement.name()),
                r.holds_in,
                r.sets_with_data,
                r.partly_in,
                verdict_badge(r.verdict),
                r.verdict.name(),
                escape(&r.summary()),
                id = escape(&row.claim.id),
                f = escape(&r.fidelity),
            );
        }
    }
    h.push_str("</table></div>\n");
    let by_name: HashMap<(&str, &str), &Analysis> = analyses
        .iter()
        .filter_map(|a| Some(((a.fidelity.as_str(), a.hyper.as_deref()?), a)))
        .collect();
    for row in claims {
        for (check, r) in row.checks.iter().zip(&row.robustness) {
            let Some(first) =
                by_name.get(&(check.fidelity.as_str(), sets[reference].name.as_str()))
            else {
                continue;
            };
            let rows: Vec<(String, Vec<u8>)> = check
                .cells
                .iter()
                .map(|&i| {
                    let c = &first.cells[i];
                    let codes = sets
                        .iter()
                        .map(|s| {
                            by_name
                                .get(&(check.fidelity.as_str(), s.name.as_str()))
                                .and_then(|a| a.cells.get(i))
                                .filter(|c| !c.l_final.is_empty() && !c.g_final.is_empty())
                                .map_or(WHITE, |c| verdict_code(c.verdict))
                        })
                        .collect();
                    (format!("{} · {}", c.comparison, c.agent), codes)
                })
                .collect();
            let map = Map {
                title: format!(
                    "{} ({}) under {}",
                    row.claim.id,
                    row.claim.statement.name(),
                    check.fidelity
                ),
                subtitle: r.summary(),
                status: r.statuses.iter().map(|&s| status_code(s)).collect(),
                rows,
                keys: &keys,
                sets,
                reference,
            };
            let _ = writeln!(
                h,
                r#"<figure id="map-{}-{}">{}</figure>"#,
                escape(&row.claim.id),
                escape(&check.fidelity),
                map_svg(&map)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shades_run_from_lightest_to_darkest() {
        assert_eq!(shade(0, 2), FIRST_SHADE);
        assert_eq!(shade(1, 2), FIRST_SHADE + 4);
        assert_eq!(shade(2, 5), FIRST_SHADE + 2);
        assert_eq!(shade(0, 1), FIRST_SHADE + 4);
        assert_eq!(palette().len(), FIRST_SHADE as usize + SHADES.len());
    }
}
