//! index.html: one self-contained page (inline CSS and SVG, no script, no network).

use std::collections::HashMap;
use std::fmt::Write;

use indoor_core::analysis::{Analysis, Cell};
use indoor_core::claims::{ClaimRow, Status};
use indoor_core::plan::{Comparison, ComparisonKind, Sweep};
use indoor_core::stats::{BootstrapCi, MannWhitneyMethod, TTest, Verdict};

use super::figures::{self, BarGroup, PhaseLine, PhasePoint, Point, RatioBar, Role, Series};
use super::fmt::{NA, df, escape, mean, num, opt, opt_p, p, pm, sem, verdict};
use super::{REPORT_SCHEMA, ReportInfo};

const CSS: &str = r#"
:root { --l: #1a9641; --g: #d7191c; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
  margin: 0 auto; padding: 1.2rem 1.6rem 4rem; max-width: 1440px; color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; margin: 0.2rem 0 0.4rem; }
h2 { font-size: 1.25rem; margin-top: 2.4rem; border-bottom: 2px solid #ddd; padding-bottom: 0.2rem; }
h3 { font-size: 1.05rem; margin: 1.6rem 0 0.4rem; }
p.note, .small { color: #555; font-size: 0.9rem; }
.banner { padding: 0.6rem 0.9rem; border-radius: 6px; margin: 0.8rem 0; font-size: 0.95rem; }
.banner.partial { background: #fff4d6; border: 1px solid #e8c15a; }
.banner.empty { background: #fde2e1; border: 1px solid #e39b98; }
.banner.complete { background: #e5f3e8; border: 1px solid #9ccaa6; }
table { border-collapse: collapse; font-size: 0.8rem; margin: 0.4rem 0 1rem; }
th, td { border: 1px solid #ddd; padding: 0.2rem 0.38rem; vertical-align: top; }
.kind { color: #777; font-size: 0.72rem; font-weight: 400; }
th { background: #f3f3f3; text-align: left; font-weight: 600; }
table.overview td:first-child { min-width: 12.5rem; }
td.n, th.n { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:target td { outline: 2px solid #4a7bd0; outline-offset: -2px; }
.scroll { overflow-x: auto; }
.kv th { width: 12rem; }
.v { display: inline-block; padding: 0.05rem 0.5rem; border-radius: 999px; font-weight: 600;
  white-space: nowrap; font-size: 0.8rem; }
.v-g { background: var(--g); color: #fff; }
.v-l { background: var(--l); color: #fff; }
.v-none { background: #eee; color: #333; border: 1px solid #ccc; }
.v-undet { background: repeating-linear-gradient(45deg, #f4f4f4, #f4f4f4 4px, #e2e2e2 4px, #e2e2e2 8px);
  color: #666; border: 1px dashed #aaa; }
.v-trivial { background: #fff; color: #888; border: 1px dotted #bbb; font-weight: 400; }
a.flag { color: #9a4d00; font-weight: 700; font-size: 0.8rem; margin-left: 0.3rem; white-space: nowrap; }
td.glance { text-align: center; min-width: 9rem; }
td.glance .sub { display: block; color: #555; font-size: 0.75rem; font-variant-numeric: tabular-nums; }
td.glance.g { background: #fbe3e3; } td.glance.l { background: #e1f2e5; }
.panels { display: flex; flex-wrap: wrap; gap: 0.6rem 1rem; align-items: flex-start; }
figure { margin: 0; }
figcaption { font-size: 0.8rem; color: #444; max-width: 440px; }
figcaption ul { margin: 0.2rem 0 0; padding-left: 1.1rem; }
svg { background: #fff; display: block; }
.legend-l { color: var(--l); font-weight: 700; } .legend-g { color: var(--g); font-weight: 700; }
code { background: #f4f4f4; padding: 0 0.2rem; border-radius: 3px; font-size: 0.85em; }
details > summary { cursor: pointer; font-weight: 600; margin: 0.6rem 0; }
dl.methods dt { font-weight: 600; margin-top: 0.6rem; }
dl.methods dd { margin-left: 1.2rem; }
nav.toc { font-size: 0.9rem; } nav.toc a { margin-right: 0.9rem; }
nav.sets { font-size: 0.9rem; margin: 0.4rem 0; } nav.sets a, nav.sets b { margin-right: 0.7rem; }
.c { display: inline-block; padding: 0.05rem 0.45rem; border-radius: 4px; font-weight: 600;
  white-space: nowrap; font-size: 0.78rem; }
.c-holds { background: #1b7837; color: #fff; } .c-partly { background: #f1b6da; color: #222; }
.c-fails { background: #762a83; color: #fff; } .c-nodata { background: #eee; color: #666; }
table.claims td.words { max-width: 26rem; }
"#;

/// What a page shows besides its own variant set's analysis.
pub struct PageContext<'a> {
    /// Every variant set of the sweep with its page file, in the sweep's order (one set: no
    /// navigation between sets).
    pub sets: &'a [(String, String)],
    /// Which of `sets` this page shows.
    pub current: usize,
    /// The claims table (on the index page only; empty elsewhere).
    pub claims: &'a [ClaimRow],
    /// Every analysis of the sweep, of every hyper-parameter set (the index page's
    /// robustness map reads them).
    pub analyses: &'a [Analysis],
}

/// Where each cell of the analysis is, by (comparison, agent).
struct Index<'a> {
    cells: HashMap<(&'a str, &'a str), usize>,
}

impl<'a> Index<'a> {
    fn new(analysis: &'a Analysis) -> Index<'a> {
        let cells = analysis
            .cells
            .iter()
            .enumerate()
            .map(|(i, c)| ((c.comparison.as_str(), c.agent.as_str()), i))
            .collect();
        Index { cells }
    }
    fn get(&self, comparison: &str, agent: &str) -> Option<usize> {
        self.cells.get(&(comparison, agent)).copied()
    }
}

/// The comparisons in order of first appearance in the analysis, and the agents.
fn comparisons(analysis: &Analysis) -> Vec<&str> {
    let mut out: Vec<&str> = Vec::new();
    for c in &analysis.cells {
        if !out.contains(&c.comparison.as_str()) {
            out.push(&c.comparison);
        }
    }
    out
}

fn agents(analysis: &Analysis) -> Vec<&str> {
    let mut out: Vec<&str> = Vec::new();
    for c in &analysis.cells {
        if !out.contains(&c.agent.as_str()) {
            out.push(&c.agent);
        }
    }
    out
}

/// A set of comparisons drawn in the same learning-curve panels: the noise levels of one
/// (layout, dynamics, G training), as the paper's low- and high-noise lines; any other
/// comparison on its own.
struct Group<'a> {
    title: String,
    /// (comparison name, legend label, σ), highest σ first.
    members: Vec<(&'a str, String, f64)>,
}

fn groups<'a>(sweep: &'a Sweep, analysis: &'a Analysis) -> Vec<Group<'a>> {
    let by_name: HashMap<&str, &Comparison> = sweep
        .comparisons
        .iter()
        .map(|c| (c.name.as_str(), c))
        .collect();
    // (layout, dynamics, G training) of a noise group; None for a comparison on its own.
    type Key = Option<(String, String, String)>;
    let mut out: Vec<(Key, Group)> = Vec::new();
    for name in comparisons(analysis) {
        let cell = analysis
            .cells
            .iter()
            .find(|c| c.comparison == name)
            .expect("listed from the cells");
        match by_name.get(name) {
            Some(c) if c.kind == ComparisonKind::Noise && c.l_train == c.target => {
                let key = (
                    c.target.layout_text().to_string() + c.target.layout_name(),
                    c.target.dynamics().to_string(),
                    c.g_train.name(),
                );
                let label = format!("σ = {}", c.target.sigma());
                let member = (name, label, c.target.sigma().get());
                if let Some((_, g)) = out.iter_mut().find(|(k, _)| k.as_ref() == Some(&key)) {
                    g.members.push(member);
                } else {
                    let title = format!(
                        "{} {} · {} · noise on the target, G trained on {}",
                        game_name(cell),
                        c.target.layout_name(),
                        c.target.dynamics(),
                        c.g_train.name()
                    );
                    out.push((
                        Some(key),
                        Group {
                            title,
                            members: vec![member],
                        },
                    ));
                }
            }
            _ => {
                let title = format!(
                    "{} {} · {} target {} · L trained on {}, G on {}",
                    game_name(cell),
                    cell.layout,
                    super::csv::kind_name(cell),
                    cell.target,
                    cell.l_train,
                    cell.g_train
                );
                out.push((
                    None,
                    Group {
                        title,
                        members: vec![(name, String::new(), f64::NAN)],
                    },
                ));
            }
        }
    }
    let mut groups: Vec<Group> = out.into_iter().map(|(_, g)| g).collect();
    for g in &mut groups {
        g.members
            .sort_by(|a, b| b.2.partial_cmp(&a.2).unwrap_or(std::cmp::Ordering::Equal));
    }
    groups
}

/// Links between the pages of the variant sets, when the sweep ran more than one.
fn variant_sets(h: &mut String, ctx: &PageContext) {
    if ctx.sets.len() < 2 {
        return;
    }
    h.push_str(r#"<nav class="sets">Variant set (docs/fidelity.md): "#);
    for (i, (name, file)) in ctx.sets.iter().enumerate() {
        if i == ctx.current {
            let _ = write!(h, "<b>{}</b>", escape(name));
        } else {
            let _ = write!(h, r#"<a href="{}">{}</a>"#, escape(file), escape(name));
        }
    }
    h.push_str("</nav>\n");
}

fn status_badge(status: Status, detail: &str) -> String {
    let class = match status {
        Status::Holds => "c-holds",
        Status::Partly => "c-partly",
        Status::Fails => "c-fails",
        Status::NoData => "c-nodata",
    };
    format!(
        r#"<span class="c {class}" title="{}">{}</span>"#,
        escape(detail),
        status.name()
    )
}

/// The paper's claims: holds, partly or fails in each variant set, and what explains a change.
fn claims(h: &mut String, ctx: &PageContext) {
    if ctx.claims.is_empty() {
        return;
    }
    h.push_str(
        r#"<h2 id="claims">The paper's claims</h2>
<p class="note">Each claim is checked in every variant set the sweep ran (<code>exact</code> is our model; the others switch on the authors' implementation details, docs/fidelity.md). <b>holds</b>: every covered cell meets the claim (for D<sub>LG</sub> and Spearman claims: the direction and the significance the paper reports); <b>partly</b>: some cells (or the direction without the significance); <b>fails</b>: none (or the opposite direction). Hover a badge for the counts. The last column names the single variants under which a claim that does not hold in the exact model holds.</p>
<div class="scroll"><table class="claims"><tr><th>claim</th><th>where</th><th>the paper says</th><th>states</th>"#,
    );
    let sets: Vec<&str> = ctx.claims[0]
        .checks
        .iter()
        .map(|c| c.fidelity.as_str())
        .collect();
    for set in &sets {
        let _ = write!(h, "<th>{}</th>", escape(set));
    }
    h.push_str("<th>made to hold by</th></tr>\n");
    for row in ctx.claims {
        let _ = write!(
            h,
            r#"<tr><td><code>{}</code></td><td>{}</td><td class="words">{}</td><td><code>{}</code></td>"#,
            escape(&row.claim.id),
            escape(&row.claim.figure),
            escape(&row.claim.text),
            escape(row.claim.statement.name())
        );
        for check in &row.checks {
            let _ = write!(h, "<td>{}</td>", status_badge(check.status, &check.detail));
        }
        let explained = if !row.made_to_hold_by.is_empty() {
            row.made_to_hold_by.join(", ")
        } else if !row.made_partly_by.is_empty() {
            format!("partly: {}", row.made_partly_by.join(", "))
        } else if row
            .checks
            .iter()
            .any(|c| c.fidelity == "exact" && c.status != Status::Holds)
        {
            "no single variant".to_string()
        } else {
            String::new()
        };
        let _ = writeln!(h, "<td>{}</td></tr>", escape(&explained));
    }
    h.push_str("</table></div>\n");
    h.push_str("<details><summary>The cells behind each claim</summary>\n<ul>\n");
    for row in ctx.claims {
        for check in &row.checks {
            let _ = writeln!(
                h,
                "<li><code>{}</code> under <code>{}</code>: {} ({})</li>",
                escape(&row.claim.id),
                escape(&check.fidelity),
                status_badge(check.status, &check.detail),
                escape(&check.detail)
            );
        }
    }
    h.push_str("</ul></details>\n");
}

/// The σ phase diagram's lines, per (game, agent): for every (layout, dynamics) with noise
/// comparisons at three or more σ, G − L at the final block against σ. Empty when no
/// (layout, dynamics) has three σ.
fn phase_lines(sweep: &Sweep, analysis: &Analysis) -> Vec<(String, Vec<PhaseLine>)> {
    let mut panels: Vec<(String, Vec<PhaseLine>)> = Vec::new();
    for c in analysis
        .cells
        .iter()
        .filter(|c| c.kind == ComparisonKind::Noise)
    {
        let Some(comparison) = sweep.comparisons.iter().find(|x| x.name == c.comparison) else {
            continue;
        };
        let title = format!("{} · {}", game_name(c), c.agent);
        let label = format!(
            "{} {}",
            comparison.target.layout_name(),
            comparison.target.dynamics()
        );
        let (g, l) = (mean(&c.g_final), mean(&c.l_final));
        let point = PhasePoint {
            sigma: comparison.target.sigma().get(),
            gap: g - l,
            lower: c.bootstrap.map_or(f64::NAN, |b| b.lower),
            upper: c.bootstrap.map_or(f64::NAN, |b| b.upper),
            verdict: c.verdict,
        };
        let panel = match panels.iter().position(|(t, _)| *t == title) {
            Some(i) => &mut panels[i].1,
            None => {
                panels.push((title, Vec::new()));
                &mut panels.last_mut().expect("just pushed").1
            }
        };
        match panel.iter_mut().find(|line| line.label == label) {
            Some(line) => line.points.push(point),
            None => panel.push(PhaseLine {
                label,
                points: vec![point],
            }),
        }
    }
    for (_, lines) in &mut panels {
        lines.retain(|l| l.points.len() >= 3);
        for l in lines.iter_mut() {
            l.points.sort_by(|a, b| a.sigma.total_cmp(&b.sigma));
        }
    }
    panels.retain(|(_, lines)| !lines.is_empty());
    panels
}

fn phase_diagram(h: &mut String, panels: &[(String, Vec<PhaseLine>)]) {
    if panels.is_empty() {
        return;
    }
    h.push_str(
        r#"<h2 id="phase">σ phase diagram</h2>
<p class="note">Where the Indoor-Training Effect starts and stops: G − L (mean final score of G minus that of L) against the target's noise level σ, with the 95 % bootstrap interval; a filled red marker is a significant G &gt; L, a filled green one L &gt; G, a hollow one no difference. One panel per game and agent type, one line per layout and dynamics.</p>
<div class="panels">
"#,
    );
    for (title, lines) in panels {
        let _ = writeln!(
            h,
            "<figure>{}</figure>",
            figures::phase_diagram(lines, title)
        );
    }
    h.push_str("</div>\n");
}

fn game_name(c: &Cell) -> &'static str {
    match c.game {
        indoor_core::layout::GameKind::Pacman => "PacMan",
        indoor_core::layout::GameKind::Pong => "Pong",
        indoor_core::layout::GameKind::Breakout => "Breakout",
    }
}

fn badge(c: &Cell) -> String {
    let (text, class) = verdict(c.verdict, c.trivial);
    format!(r#"<span class="v {class}">{}</span>"#, escape(text))
}

/// The mark of a cell whose non-parametric verdict (Mann–Whitney, Holm) is not the paper's
/// (Student, Holm): a link to its row of the rank-statistics table. Empty otherwise.
fn rank_flag(i: usize, c: &Cell) -> String {
    if c.trivial || !c.verdicts_differ {
        return String::new();
    }
    let (text, _) = verdict(c.rank_verdict, c.trivial);
    format!(
        r##"<a class="flag" href="#rank-{i}" title="the Mann–Whitney verdict differs: {}">≠ rank</a>"##,
        escape(text)
    )
}

fn has_data(c: &Cell) -> bool {
    c.n_l > 0 || c.n_g > 0
}

pub fn page(sweep: &Sweep, analysis: &Analysis, info: &ReportInfo, ctx: &PageContext) -> String {
    let mut h = String::with_capacity(1 << 20);
    let title = format!("Indoor-Training Effect report: {}", info.sweep_id);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <meta name=\"generator\" content=\"indoor report (schema {REPORT_SCHEMA})\">\n\
         <title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n",
        escape(&title)
    );
    header(&mut h, sweep, analysis, info);
    variant_sets(&mut h, ctx);
    let phase = phase_lines(sweep, analysis);
    let _ = writeln!(
        h,
        r##"<nav class="toc">{}{}<a href="#glance">At a glance</a><a href="#overview">Overview table</a><a href="#ranks">Rank statistics</a>{}<a href="#curves">Learning curves</a><a href="#exploration">Exploration</a><a href="#dlg">D_LG and outcome</a><a href="#regret">Regret</a><a href="#methods">Methods</a><a href="#files">Files</a></nav>"##,
        if ctx.claims.is_empty() {
            ""
        } else {
            r##"<a href="#claims">Claims</a>"##
        },
        if ctx.current == 0 && !sweep.hyper_sets.is_empty() {
            r##"<a href="#robustness">Robustness</a>"##
        } else {
            ""
        },
        if phase.is_empty() {
            ""
        } else {
            r##"<a href="#phase">σ phase diagram</a>"##
        }
    );
    claims(&mut h, ctx);
    if ctx.current == 0 {
        super::robustness::section(&mut h, sweep, ctx.analyses, ctx.claims);
    }
    glance(&mut h, analysis);
    overview(&mut h, sweep, analysis);
    rank_statistics(&mut h, analysis);
    phase_diagram(&mut h, &phase);
    curves(&mut h, sweep, analysis);
    exploration(&mut h, analysis);
    d_lg(&mut h, analysis);
    regret(&mut h, analysis);
    methods(&mut h, sweep, analysis);
    files(&mut h, analysis);
    h.push_str("</body>\n</html>\n");
    h
}

fn header(h: &mut String, sweep: &Sweep, analysis: &Analysis, info: &ReportInfo) {
    let _ = writeln!(
        h,
        "<h1>The Indoor-Training Effect: sweep <code>{}</code></h1>",
        escape(&info.sweep_id)
    );
    let p = &sweep.protocol;
    let n_seeds: Vec<usize> = analysis.cells.iter().flat_map(|c| [c.n_l, c.n_g]).collect();
    let (lo, hi) = (
        n_seeds.iter().copied().min().unwrap_or(0),
        n_seeds.iter().copied().max().unwrap_or(0),
    );
    let seeds = sweep.seeds as usize;
    if analysis.cells.iter().all(|c| !has_data(c)) {
        let _ = writeln!(
            h,
            r#"<div class="banner empty"><b>No results yet.</b> The store has no finished run for any comparison of this sweep ({} of {} jobs done). Every figure below is empty.</div>"#,
            info.jobs_done, info.jobs_total
        );
    } else if lo < seeds || info.jobs_done < info.jobs_total {
        let _ = writeln!(
            h,
            r#"<div class="banner partial"><b>Partial sweep:</b> {} of {} jobs done. Each L or G side of a cell has between <b>{lo}</b> and <b>{hi}</b> of the {seeds} seeds (column <i>n</i> of the overview gives each cell's count); the numbers are those of the seeds present and will change as the sweep goes on.</div>"#,
            info.jobs_done, info.jobs_total
        );
    } else {
        let _ = writeln!(
            h,
            r#"<div class="banner complete"><b>Complete sweep:</b> {} of {} jobs done; every cell has all {seeds} seed(s) for L and for G.</div>"#,
            info.jobs_done, info.jobs_total
        );
    }
    h.push_str(r#"<table class="kv">"#);
    let mut row = |k: &str, v: &str| {
        let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", escape(k), v);
    };
    row("sweep", &format!("<code>{}</code>", escape(&info.sweep_id)));
    row("store", &format!("<code>{}</code>", escape(&info.store)));
    row("generated", &escape(&info.generated_at));
    row(
        "progress",
        &format!(
            "{} of {} jobs; {} of {} seeds per side of a cell (min–max {lo}–{hi})",
            info.jobs_done,
            info.jobs_total,
            if lo == hi {
                lo.to_string()
            } else {
                format!("{lo}–{hi}")
            },
            seeds
        ),
    );
    row(
        "protocol",
        &format!(
            "{} blocks × {} training episodes; after each block {} greedy test episodes on every target; step cap {}",
            p.blocks, p.train_episodes_per_block, p.test_episodes, p.max_steps
        ),
    );
    if let Some(set) = &analysis.hyper {
        row(
            "hyper-parameter set",
            &format!(
                r##"<code>{}</code>: the reference of the sweep's {} sets; the <a href="index.html#robustness">robustness map</a> shows every set"##,
                escape(set),
                sweep.hyper_sets.len()
            ),
        );
    }
    row(
        "agents",
        &escape(
            &sweep
                .agents
                .iter()
                .map(|a| a.name())
                .collect::<Vec<_>>()
                .join(", "),
        ),
    );
    row(
        "comparisons",
        &format!(
            "{} ({} cells with the agent types; sweep seed {})",
            sweep.comparisons.len(),
            analysis.cells.len(),
            sweep.sweep_seed
        ),
    );
    if !info.provenance.is_empty() {
        row("provenance", &escape(&info.provenance));
    }
    h.push_str("</table>\n");
    let _ = writeln!(
        h,
        r#"<p class="note"><span class="legend-l">L</span> (Learnability) trains on the target itself; <span class="legend-g">G</span> (Generalization) trains on another MDP (the noise-free one, or another dynamics) and is tested on the target. The Indoor-Training Effect holds where G ends significantly above L: verdict <span class="v v-g">G &gt; L</span>.</p>"#
    );
}

/// The verdict matrix: comparisons × agent types.
fn glance(h: &mut String, analysis: &Analysis) {
    let idx = Index::new(analysis);
    let agents = agents(analysis);
    let live: Vec<&Cell> = analysis.cells.iter().filter(|c| !c.trivial).collect();
    let count = |v: Verdict| live.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        h,
        r##"<h2 id="glance">At a glance: where does G beat L?</h2>
<p>Of {} non-trivial cells (comparison × agent type): <span class="v v-g">G &gt; L</span> {} · <span class="v v-l">L &gt; G</span> {} · <span class="v v-none">no difference</span> {} · <span class="v v-undet">undetermined</span> {} (Student t-test at the final block, Holm-adjusted across the sweep, α = {}). The Mann–Whitney verdict differs in {} (<a class="flag" href="#ranks">≠ rank</a>).</p>"##,
        live.len(),
        count(Verdict::GBetter),
        count(Verdict::LBetter),
        count(Verdict::NoDifference),
        count(Verdict::Undetermined),
        indoor_core::stats::ALPHA,
        live.iter().filter(|c| c.verdicts_differ).count()
    );
    h.push_str(r#"<div class="scroll"><table><tr><th>comparison (target vs G training)</th>"#);
    for a in &agents {
        let _ = write!(h, "<th>{}</th>", escape(a));
    }
    h.push_str("</tr>\n");
    for name in comparisons(analysis) {
        let _ = write!(h, "<tr><td>{}</td>", escape(name));
        for a in &agents {
            match idx.get(name, a) {
                Some(i) => {
                    let c = &analysis.cells[i];
                    let tint = match (c.trivial, c.verdict) {
                        (false, Verdict::GBetter) => " g",
                        (false, Verdict::LBetter) => " l",
                        _ => "",
                    };
                    let diff = mean(&c.g_final) - mean(&c.l_final);
                    let _ = write!(
                        h,
                        r##"<td class="glance{tint}"><a href="#cell-{i}">{}</a>{}<span class="sub">G − L = {} · p<sub>Holm</sub> = {} · n = {}/{}</span></td>"##,
                        badge(c),
                        rank_flag(i, c),
                        num(diff, 3),
                        p(c.p_holm),
                        c.n_l,
                        c.n_g
                    );
                }
                None => h.push_str("<td class=\"glance\">—</td>"),
            }
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table></div>\n");
}

fn overview(h: &mut String, sweep: &Sweep, analysis: &Analysis) {
    let per_side = sweep.protocol.blocks * sweep.protocol.test_episodes;
    h.push_str(
        r#"<h2 id="overview">Overview table</h2>
<p class="note">One row per comparison × agent type. Scores are the mean test score at the final block across seeds (± SEM). The tests compare G with L at the final block; <i>p<sub>Holm</sub></i> is the Student p-value adjusted across all non-trivial cells and decides the verdict. “n/a”: undefined (e.g. one seed, or zero variance), never 0. A <span class="kind">≠ rank</span> mark beside a verdict: the Mann–Whitney verdict differs (see the rank statistics). Hover a header for its meaning, a p-value for its t and df; docs/report.md explains every column, and summary.csv has them all at full precision.</p>
<div class="scroll"><table class="overview">
<tr><th>comparison <span class="kind">kind</span></th><th>agent</th><th>verdict</th>
<th class="n" title="mean final test score of L ± SEM">L final</th>
<th class="n" title="mean final test score of G ± SEM">G final</th>
<th class="n" title="mean(G) − mean(L) at the final block, with the percentile bootstrap CI">G − L [95% CI]</th>
<th class="n" title="Student two-sided t-test, equal variances (the paper's test), unadjusted">Student p</th>
<th class="n" title="Student p, Holm-adjusted across the non-trivial cells; decides the verdict at 0.05">p<sub>Holm</sub></th>
<th class="n" title="Welch's unequal-variance t-test, two-sided">Welch p</th>
<th class="n" title="paired t-test over the seeds present on both sides (same δ draw)">paired p</th>
<th class="n" title="Hedges' g of G against L (pooled SD, small-sample corrected)">Hedges g</th>
<th class="n" title="D_LG = P_L + P_G by state coverage (the paper's count), mean ± SEM over paired seeds, in %; by action in the exploration table">D<sub>LG</sub> %</th>
<th class="n" title="L regret / G regret; above 1 G came closer to the DP optimum R*">regret L/G</th>
<th class="n" title="seeds with a curve: L / G / paired; below, test episodes cut by the step cap, L / G (of n × blocks × test episodes per side)">n<br><span class="kind">truncated</span></th></tr>
"#,
    );
    for (i, c) in analysis.cells.iter().enumerate() {
        let ci = match c.bootstrap {
            Some(b) => format!(
                "{} [{}, {}]",
                num(b.estimate, 3),
                num(b.lower, 3),
                num(b.upper, 3)
            ),
            None => NA.into(),
        };
        // A p-value cell, its t and df in the tooltip.
        let test = |t: &Option<TTest>| match t {
            Some(t) => format!(
                "<td class=\"n\" title=\"t = {}, df = {}\">{}</td>",
                num(t.statistic, 4),
                df(t.df),
                p(t.p_value)
            ),
            None => format!("<td class=\"n\">{NA}</td>"),
        };
        let d_lg = c
            .exploration
            .as_ref()
            .map_or(NA.to_string(), |e| pm(e.by_state.d_lg, e.by_state.d_lg_sem));
        let _ = writeln!(
            h,
            "<tr id=\"cell-{i}\"><td>{} <span class=\"kind\">{}</span></td><td>{}</td><td>{}{}</td>\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             {}<td class=\"n\">{}</td>{}{}\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{} / {} / {}<br><span class=\"kind\" title=\"of {} and {} test episodes\">cut {} / {}</span></td></tr>",
            escape(&c.comparison),
            escape(&super::csv::kind_name(c)),
            escape(&c.agent),
            badge(c),
            rank_flag(i, c),
            pm(mean(&c.l_final), sem(&c.l_final)),
            pm(mean(&c.g_final), sem(&c.g_final)),
            ci,
            test(&c.student),
            p(c.p_holm),
            test(&c.welch),
            test(&c.paired),
            num(c.hedges_g, 3),
            d_lg,
            opt(c.regret.as_ref().map(|r| r.ratio), 3),
            c.n_l,
            c.n_g,
            c.n_paired,
            c.n_l * per_side,
            c.n_g * per_side,
            c.l_truncated,
            c.g_truncated,
        );
    }
    h.push_str("</table></div>\n");
}

fn rank_statistics(h: &mut String, analysis: &Analysis) {
    h.push_str(
        r#"<h2 id="ranks">Rank statistics for bimodal returns</h2>
<p class="note">A PacMan, Pong or Breakout episode ends near +500 (won) or near −500 (lost), so the seeds' final scores are often two clumps, not a bell. Beside the paper's t-test: the Mann–Whitney U test (its p-value Holm-adjusted across the same cells), the probability of improvement P(G &gt; L) (a random G seed's final score beats a random L seed's; ties count ½), the interquartile mean (IQM, the mean of the middle 50 %) of each side, all with percentile bootstrap 95 % intervals, and the share of seeds that won the final block (final score above the win threshold, 0: the midpoint of ±500). The verdict stays the paper's; <i>rank verdict</i> is the Mann–Whitney one, and <span class="kind">≠</span> marks the cells where the two differ. Definitions in docs/report.md.</p>
<div class="scroll"><table>
<tr><th>comparison <span class="kind">kind</span></th><th>agent</th><th>verdict</th><th title="Mann–Whitney p_Holm at 0.05, direction from P(G > L) against ½">rank verdict</th>
<th class="n" title="Mann–Whitney U of G (pairs G > L, ties ½); exact or normal approximation">MW U</th>
<th class="n" title="Mann–Whitney two-sided p, unadjusted">MW p</th>
<th class="n" title="Mann–Whitney p, Holm-adjusted across the non-trivial cells; decides the rank verdict at 0.05">MW p<sub>Holm</sub></th>
<th class="n" title="P(G > L) + ½ P(G = L) over seed pairs, percentile bootstrap 95 % CI">P(G &gt; L) [95% CI]</th>
<th class="n" title="interquartile mean of L's final scores, percentile bootstrap 95 % CI">L IQM [95% CI]</th>
<th class="n" title="interquartile mean of G's final scores, percentile bootstrap 95 % CI">G IQM [95% CI]</th>
<th class="n" title="share of seeds whose final block was won (score above the win threshold), L / G">won final block L / G</th></tr>
"#,
    );
    let ci = |b: Option<BootstrapCi>, digits| match b {
        Some(b) => format!(
            "{} [{}, {}]",
            num(b.estimate, digits),
            num(b.lower, digits),
            num(b.upper, digits)
        ),
        None => NA.into(),
    };
    let share = |x: f64| {
        if x.is_nan() {
            NA.to_string()
        } else {
            format!("{:.0} %", x * 100.0)
        }
    };
    for (i, c) in analysis.cells.iter().enumerate() {
        let differs = if !c.trivial && c.verdicts_differ {
            r#" <span class="kind" title="differs from the paper's verdict">≠</span>"#
        } else {
            ""
        };
        let (rank_text, rank_class) = verdict(c.rank_verdict, c.trivial);
        let (u, method) = match c.mann_whitney {
            Some(t) => (
                num(t.u, 4),
                match t.method {
                    MannWhitneyMethod::Exact => "exact",
                    MannWhitneyMethod::Asymptotic => "normal approximation",
                },
            ),
            None => (NA.to_string(), ""),
        };
        let _ = writeln!(
            h,
            "<tr id=\"rank-{i}\"><td><a href=\"#cell-{i}\">{}</a> <span class=\"kind\">{}</span></td><td>{}</td><td>{}</td>\
             <td><span class=\"v {rank_class}\">{}</span>{differs}</td>\
             <td class=\"n\" title=\"{method}\">{u}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{} / {}</td></tr>",
            escape(&c.comparison),
            escape(&super::csv::kind_name(c)),
            escape(&c.agent),
            badge(c),
            escape(rank_text),
            opt_p(c.mann_whitney.map(|t| t.p_value)),
            p(c.p_holm_mann_whitney),
            ci(c.improvement, 3),
            ci(c.l_iqm, 1),
            ci(c.g_iqm, 1),
            share(c.l_win_share),
            share(c.g_win_share),
        );
    }
    h.push_str("</table></div>\n");
}

fn curves(h: &mut String, sweep: &Sweep, analysis: &Analysis) {
    let idx = Index::new(analysis);
    let agents = agents(analysis);
    let per_block = sweep.protocol.train_episodes_per_block;
    let _ = writeln!(
        h,
        r#"<h2 id="curves">Learning curves</h2>
<p class="note">Mean test score against training episodes (block × {per_block}) of <span class="legend-l">L (green)</span> and <span class="legend-g">G (red)</span>, with ±1 SEM bands across seeds. As in the paper's panels, the noise levels of one layout and dynamics share a panel: the highest σ solid, the next dashed with ×, then dotted with ○. One panel per agent type.</p>"#
    );
    for (k, g) in groups(sweep, analysis).iter().enumerate() {
        let _ = writeln!(
            h,
            "<h3 id=\"group-{k}\">{}</h3>\n<div class=\"panels\">",
            escape(&g.title)
        );
        for a in &agents {
            let mut series = Vec::new();
            let mut items = String::new();
            for (style, (name, label, _)) in g.members.iter().enumerate() {
                let Some(i) = idx.get(name, a) else { continue };
                let c = &analysis.cells[i];
                series.push(Series {
                    role: Role::L,
                    style,
                    label: label.clone(),
                    curve: &c.l_curve,
                });
                series.push(Series {
                    role: Role::G,
                    style,
                    label: label.clone(),
                    curve: &c.g_curve,
                });
                let _ = write!(
                    items,
                    r##"<li>{}{} p<sub>Holm</sub> = {}, n = {}/{} (<a href="#cell-{i}">row</a>)</li>"##,
                    if label.is_empty() {
                        String::new()
                    } else {
                        format!("{}: ", escape(label))
                    },
                    badge(c),
                    p(c.p_holm),
                    c.n_l,
                    c.n_g
                );
            }
            if series.is_empty() {
                continue;
            }
            // Four agent types (the paper's four panels) fit side by side.
            let width = if agents.len() > 3 { 340.0 } else { 440.0 };
            let svg = figures::curves_panel(a, &series, per_block, width);
            let _ = writeln!(
                h,
                "<figure>{svg}<figcaption><ul>{items}</ul></figcaption></figure>"
            );
        }
        h.push_str("</div>\n");
    }
}

fn exploration(h: &mut String, analysis: &Analysis) {
    h.push_str(
        r#"<h2 id="exploration">Exploration</h2>
<p class="note">For the (state, action) pairs of the target met by L or by G during training: P<sub>LG</sub> met by both, P<sub>L</sub> only by L, P<sub>G</sub> only by G, in % of the pairs met by either; D<sub>LG</sub> = P<sub>L</sub> + P<sub>G</sub>. <i>By state</i> counts a pair as met when its state was visited (the paper's code); <i>by action</i> only when that action was taken there. Means over the seeds present on both sides; D<sub>LG</sub> ± SEM.</p>
<div class="scroll"><table>
<tr><th rowspan="2">comparison</th><th rowspan="2">agent</th><th colspan="4">by state (paper)</th><th colspan="4">by action taken</th><th rowspan="2" class="n">paired seeds</th></tr>
<tr><th class="n">P<sub>LG</sub></th><th class="n">P<sub>L</sub></th><th class="n">P<sub>G</sub></th><th class="n">D<sub>LG</sub></th><th class="n">P<sub>LG</sub></th><th class="n">P<sub>L</sub></th><th class="n">P<sub>G</sub></th><th class="n">D<sub>LG</sub></th></tr>
"#,
    );
    for c in &analysis.cells {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td>",
            escape(&c.comparison),
            escape(&c.agent)
        );
        match &c.exploration {
            Some(e) => {
                for cov in [&e.by_state, &e.by_action] {
                    let _ = write!(
                        h,
                        "<td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>",
                        num(cov.p_lg, 3),
                        num(cov.p_l, 3),
                        num(cov.p_g, 3),
                        pm(cov.d_lg, cov.d_lg_sem)
                    );
                }
            }
            None => {
                for _ in 0..8 {
                    let _ = write!(h, "<td class=\"n\">{NA}</td>");
                }
            }
        }
        let _ = writeln!(h, "<td class=\"n\">{}</td></tr>", c.n_paired);
    }
    h.push_str("</table></div>\n");
    h.push_str(
        r#"<h3>Exploration grids</h3>
<p class="note">One seed (the lowest paired one) per cell, state coverage as in the paper's Fig. 6 (b, d): target states on x, actions on y; <b style="color:#888">grey</b> both agents, <span class="legend-l">green</span> only L, <span class="legend-g">red</span> only G, white neither.</p>
<details open><summary>Grids of every comparison × agent type</summary>
"#,
    );
    let mut any = false;
    for (i, c) in analysis.cells.iter().enumerate() {
        let Some(e) = &c.exploration else { continue };
        any = true;
        let title = format!(
            "{} · {} · seed {} · D_LG {} % (P_L {}, P_G {})",
            c.comparison,
            c.agent,
            e.grid.seed,
            num(
                e.by_state
                    .per_seed_d_lg
                    .first()
                    .copied()
                    .unwrap_or(f64::NAN),
                3
            ),
            num(e.by_state.p_l, 3),
            num(e.by_state.p_g, 3),
        );
        let _ = writeln!(
            h,
            r##"<figure id="grid-{i}">{}</figure>"##,
            figures::exploration_grid(&e.grid, &title)
        );
    }
    if !any {
        h.push_str("<p>No cell has a seed on both sides yet: no grid.</p>\n");
    }
    h.push_str("</details>\n");
}

/// A t-test between two groups of cells, as the figures' subtitles say it.
fn t_test_text(test: Option<TTest>) -> String {
    match test {
        Some(t) => format!(
            "Student t = {}, df = {}, p = {}",
            num(t.statistic, 3),
            df(t.df),
            p(t.p_value)
        ),
        None => format!("t-test {NA} (a group is empty)"),
    }
}

fn d_lg(h: &mut String, analysis: &Analysis) {
    let g = &analysis.d_lg_by_verdict;
    let test = t_test_text(g.test);
    let _ = writeln!(
        h,
        r#"<h2 id="dlg">D<sub>LG</sub> and the outcome</h2>
<p class="note">As the paper's Fig. 6 (e, f): mean D<sub>LG</sub> (state coverage) of the non-trivial cells where G &gt; L, against all the others (L &gt; G, no difference, undetermined), with SEM whiskers and each cell as a dot; two-sided Student t-test between the groups; then the same per game with G &gt; L against L &gt; G, as the paper's panels. Then, per game, Spearman's ρ between a cell's D<sub>LG</sub> and R<sub>G</sub> − R<sub>L</sub> (its final mean scores); the paper reports ρ = 0.43 for PacMan and 0.26 for Pong, both p &lt; 0.005, for "R<sub>LG</sub> = R<sub>G</sub> − R<sub>L</sub>", although its own finding (D<sub>LG</sub> higher where L &gt; G) implies a negative ρ for that difference: its figure may be for R<sub>L</sub> − R<sub>G</sub>, which flips the sign.</p>
<div class="panels"><figure>{}<figcaption>{}</figcaption></figure>"#,
        figures::d_lg_bars(
            &[
                BarGroup {
                    label: "G > L".into(),
                    values: &g.g_better_d_lg,
                    color: figures::GROUP_G_COLOR
                },
                BarGroup {
                    label: "not G > L".into(),
                    values: &g.others_d_lg,
                    color: figures::GROUP_OTHER_COLOR
                },
            ],
            "D_LG by verdict",
            &test
        ),
        escape(&test)
    );
    // Per game, G > L against L > G (the paper's "vice-versa").
    for groups in &analysis.d_lg_by_verdict_per_game {
        let test = t_test_text(groups.test);
        let _ = writeln!(
            h,
            "<figure>{}<figcaption>{}</figcaption></figure>",
            figures::d_lg_bars(
                &[
                    BarGroup {
                        label: "G > L".into(),
                        values: &groups.g_better_d_lg,
                        color: figures::GROUP_G_COLOR
                    },
                    BarGroup {
                        label: "L > G".into(),
                        values: &groups.l_better_d_lg,
                        color: figures::GROUP_OTHER_COLOR
                    },
                ],
                &format!("{}: D_LG by verdict", game_label(groups.game)),
                &test
            ),
            escape(&test)
        );
    }
    for corr in &analysis.correlations {
        let points: Vec<Point> = analysis
            .cells
            .iter()
            .filter(|c| c.game == corr.game && !c.trivial)
            .filter_map(|c| {
                let e = c.exploration.as_ref()?;
                Some(Point {
                    x: e.by_state.d_lg,
                    y: mean(&c.g_final) - mean(&c.l_final),
                    verdict: c.verdict,
                    label: format!("{} · {}", c.comparison, c.agent),
                })
            })
            .collect();
        let sub = match corr.spearman {
            Some(s) => format!(
                "Spearman ρ = {}, p = {}, n = {}",
                num(s.rho, 3),
                p(s.p_value),
                s.n
            ),
            None => format!("Spearman ρ {NA} (n = {})", corr.n),
        };
        let _ = writeln!(
            h,
            "<figure>{}</figure>",
            figures::scatter(
                &points,
                &format!("{}: D_LG vs R_G - R_L", game_label(corr.game)),
                &sub
            )
        );
    }
    h.push_str("</div>\n<table><tr><th>game</th><th class=\"n\">cells</th><th class=\"n\">Spearman ρ</th><th class=\"n\">p</th></tr>\n");
    for corr in &analysis.correlations {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
            game_label(corr.game),
            corr.n,
            opt(corr.spearman.map(|s| s.rho), 3),
            opt_p(corr.spearman.map(|s| s.p_value))
        );
    }
    if analysis.correlations.is_empty() {
        let _ = writeln!(
            h,
            "<tr><td colspan=\"4\">no cell with exploration data yet</td></tr>"
        );
    }
    h.push_str("</table>\n");
}

fn game_label(g: indoor_core::layout::GameKind) -> &'static str {
    match g {
        indoor_core::layout::GameKind::Pacman => "PacMan",
        indoor_core::layout::GameKind::Pong => "Pong",
        indoor_core::layout::GameKind::Breakout => "Breakout",
    }
}

fn regret(h: &mut String, analysis: &Analysis) {
    h.push_str(
        r#"<h2 id="regret">Regret</h2>
<p class="note">R* is the optimal expected undiscounted return of the target from its start state within the step cap, by dynamic programming on the explicit model (for a noisy target, averaged over the δ draws of its first seeds). The regret of a curve is Σ over its blocks of (R* − mean score); the ratio is L regret / G regret, above 1 where G came closer to the optimum. Trivial cells (L = G) are left out of the figure.</p>
"#,
    );
    let bars: Vec<RatioBar> = analysis
        .cells
        .iter()
        .filter(|c| !c.trivial && c.regret.is_some())
        .map(|c| {
            let r = c.regret.as_ref().expect("filtered");
            RatioBar {
                label: format!("{} · {}", c.comparison, c.agent),
                // A ratio of regrets that are not both positive says nothing on a log axis.
                ratio: if r.l_regret > 0.0 && r.g_regret > 0.0 {
                    r.ratio
                } else {
                    f64::NAN
                },
                tooltip: format!(
                    "R* {}, L regret {}, G regret {}",
                    num(r.r_star, 4),
                    num(r.l_regret, 4),
                    num(r.g_regret, 4)
                ),
            }
        })
        .collect();
    if bars.is_empty() {
        h.push_str("<p>No cell has both curves yet: no regret.</p>\n");
    } else {
        let _ = writeln!(
            h,
            "<figure>{}</figure>",
            figures::regret_bars(&bars, "Regret ratio per comparison and agent type")
        );
    }
    h.push_str("<div class=\"scroll\"><table><tr><th>comparison</th><th>agent</th><th class=\"n\">R*</th><th class=\"n\">δ draws</th><th class=\"n\">L regret</th><th class=\"n\">G regret</th><th class=\"n\">L / G</th></tr>\n");
    for c in &analysis.cells {
        let Some(r) = &c.regret else { continue };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
            escape(&c.comparison),
            escape(&c.agent),
            num(r.r_star, 4),
            r.noise_draws,
            num(r.l_regret, 4),
            num(r.g_regret, 4),
            num(r.ratio, 3)
        );
    }
    h.push_str("</table></div>\n");
}

fn methods(h: &mut String, sweep: &Sweep, analysis: &Analysis) {
    let boot = analysis.cells.iter().find_map(|c| c.bootstrap);
    let (resamples, level) = boot.map_or((NA.to_string(), NA.to_string()), |b| {
        (b.resamples.to_string(), format!("{}", b.level * 100.0))
    });
    let draws = analysis
        .cells
        .iter()
        .filter_map(|c| c.regret.as_ref())
        .map(|r| r.noise_draws)
        .max();
    let _ = writeln!(
        h,
        r#"<h2 id="methods">Methods</h2>
<dl class="methods">
<dt>Scores and curves</dt><dd>After each of the {blocks} blocks of {per_block} training episodes, the agent plays {tests} greedy test episodes on the target (step cap {cap}); a point of a curve is their mean return. Curves show the mean over seeds ± the standard error of the mean (SEM, ddof = 1; the paper's error bars are SEM though its text says standard deviation). With one seed the SEM is undefined: no band, “n/a”.</dd>
<dt>Final-point tests</dt><dd>At the final block, across seeds: the two-sided Student t-test with pooled variance (the paper's test), Welch's unequal-variance t-test, and the paired t-test over the seeds present on both sides (L and G of one seed face the same δ draw). Statistics are signed G − L. Degenerate data (fewer than three values, or both samples constant) give no test (“n/a”), never p = 0.</dd>
<dt>Effect size</dt><dd>Hedges' g of G against L: (mean G − mean L) / pooled SD × (1 − 3 / (4 (n<sub>G</sub> + n<sub>L</sub>) − 9)).</dd>
<dt>Bootstrap</dt><dd>Percentile {level} % interval of mean(G) − mean(L) from {resamples} resamples of each group independently, with replacement (numpy's linear quantiles). Generator PCG64-MCG seeded with {bseed} XOR the sweep seed {sseed} = {seed}, so the interval is reproducible.</dd>
<dt>Holm adjustment and verdict</dt><dd>The Student p-values of all non-trivial cells of the sweep (comparison × agent type; a cell is trivial when L and G are the same training, a σ = 0 target) are Holm–Bonferroni adjusted together; undefined p-values are left out and stay undefined. Verdict: G &gt; L or L &gt; G when p<sub>Holm</sub> &lt; {alpha} (direction from the sign of the mean difference), otherwise no difference; undetermined when the test is undefined. A partial sweep's adjustment covers the cells present, so verdicts may change as it fills.</dd>
<dt>Rank statistics</dt><dd>For final scores that are two clumps (won near +500, lost near −500). Mann–Whitney U, two-sided, as scipy.stats.mannwhitneyu: exact null distribution when there are no ties and the smaller side has at most {mw_exact} seeds, otherwise the normal approximation with tie and continuity corrections; its p-values are Holm-adjusted across the same cells as Student's, and the rank verdict is G &gt; L or L &gt; G when that p<sub>Holm</sub> &lt; {alpha}, the direction from P(G &gt; L) against ½. P(G &gt; L) = P(X &gt; Y) + ½ P(X = Y) over the seeds' final scores, = U / (n<sub>G</sub> n<sub>L</sub>) (rliable's probability of improvement); IQM = scipy.stats.trim_mean(x, 0.25), ⌊n/4⌋ values cut from each end. Their intervals are percentile bootstraps like the one above ({level} %, {resamples} resamples, each side resampled independently), on generator streams derived from the same seed. A seed won its final block when its final score is above 0, the midpoint of the terminal rewards ±500 (docs/report.md says why).</dd>
<dt>Exploration</dt><dd>The states visited and (state, action) rows taken during training, mapped into the target MDP by state identity. Per seed present on both sides, P<sub>LG</sub>, P<sub>L</sub>, P<sub>G</sub> are percentages of the pairs met by either agent, D<sub>LG</sub> = P<sub>L</sub> + P<sub>G</sub>; the table gives their means over seeds and D<sub>LG</sub>'s SEM. D<sub>LG</sub> by verdict: a two-sided Student t-test between the cells with G &gt; L and the other non-trivial cells. Spearman's ρ (average ranks, t approximation for p, as scipy) per game between D<sub>LG</sub> and R<sub>G</sub> − R<sub>L</sub> (final mean scores); with two cells ρ is ±1 and its p “n/a”, with fewer cells or constant values both are “n/a”.</dd>
<dt>Regret</dt><dd>R* = the optimal expected undiscounted return of the target from its start state within {cap} steps, by dynamic programming on the explicit model; for a noisy target the mean of R* over the δ draws of the first {ndraws} seed(s) (option: {odraws}). Regret of a curve = Σ over blocks of (R* − mean score); the ratio is L regret / G regret. The paper defines no regret; this definition is ours (SPEC 6). The test scores may exceed an R* averaged over other draws, so a regret can be negative: read the ratio with the table.</dd>
</dl>"#,
        blocks = sweep.protocol.blocks,
        per_block = sweep.protocol.train_episodes_per_block,
        tests = sweep.protocol.test_episodes,
        cap = sweep.protocol.max_steps,
        bseed = analysis.bootstrap_seed,
        sseed = sweep.sweep_seed,
        seed = analysis.bootstrap_seed ^ sweep.sweep_seed,
        alpha = indoor_core::stats::ALPHA,
        mw_exact = indoor_core::stats::MANN_WHITNEY_EXACT_MAX,
        ndraws = draws.map_or(NA.to_string(), |d| d.to_string()),
        odraws = analysis.regret_noise_draws,
    );
}

fn files(h: &mut String, analysis: &Analysis) {
    let json = super::analysis_file(&analysis.fidelity);
    let _ = writeln!(
        h,
        r#"<h2 id="files">Files</h2>
<p>Beside this page: <a href="summary.csv">summary.csv</a> (the overview table, one row per cell, full precision), <a href="curves.csv">curves.csv</a> (every point of every curve, long format), <a href="exploration.csv">exploration.csv</a> (P<sub>LG</sub>, P<sub>L</sub>, P<sub>G</sub>, D<sub>LG</sub> by state and by action), <a href="{json}">{json}</a> (this variant set's whole analysis, including every seed's final score) and <a href="report.json">report.json</a> (the sweep, the claims, this report's provenance and the analysis file of every variant set). Undefined numbers are empty in the CSV files and null in the JSON.</p>"#,
        json = escape(&json)
    );
}
