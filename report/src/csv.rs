//! The report's tables as CSV (RFC 4180): summary.csv, curves.csv, exploration.csv,
//! claims.csv and, for a sweep with hyper-parameter sets, robustness.csv.
//! Numbers are written with Rust's shortest round-trip representation, so they are the
//! values in report.json; a NaN or infinite value is an empty field.

use indoor_core::analysis::{Analysis, Cell, Coverage};
use indoor_core::claims::ClaimRow;
use indoor_core::plan::{HyperKey, Sweep};
use indoor_core::stats::MannWhitneyMethod;

use super::fmt::{mean, sem, verdict_code};

/// Rows of fields, written as CSV.
#[derive(Default)]
pub struct Table {
    out: String,
}

/// One field.
pub enum Field<'a> {
    Text(&'a str),
    Number(f64),
    Count(u64),
    Flag(bool),
}

/// A text field, quoted when it contains a comma, a quote or a line break.
pub fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) || s.starts_with(' ') || s.ends_with(' ') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A number field: empty when NaN or infinite.
pub fn number(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

impl Table {
    pub fn new(header: &[&str]) -> Table {
        let mut t = Table::default();
        t.out.push_str(
            &header
                .iter()
                .map(|h| quote(h))
                .collect::<Vec<_>>()
                .join(","),
        );
        t.out.push_str("\r\n");
        t
    }

    pub fn row(&mut self, fields: &[Field]) {
        let cells: Vec<String> = fields
            .iter()
            .map(|f| match f {
                Field::Text(s) => quote(s),
                Field::Number(x) => number(*x),
                Field::Count(n) => n.to_string(),
                Field::Flag(b) => b.to_string(),
            })
            .collect();
        self.out.push_str(&cells.join(","));
        self.out.push_str("\r\n");
    }

    pub fn finish(self) -> String {
        self.out
    }
}

fn opt_n(x: Option<f64>) -> Field<'static> {
    Field::Number(x.unwrap_or(f64::NAN))
}

pub const SUMMARY_HEADER: &[&str] = &[
    "comparison",
    "kind",
    "game",
    "layout",
    "target",
    "l_train",
    "g_train",
    "agent",
    "trivial",
    "verdict",
    "n_l",
    "n_g",
    "n_paired",
    "l_final_mean",
    "l_final_sem",
    "g_final_mean",
    "g_final_sem",
    "g_minus_l",
    "student_t",
    "student_df",
    "student_p",
    "p_holm",
    "welch_t",
    "welch_df",
    "welch_p",
    "paired_t",
    "paired_df",
    "paired_p",
    "hedges_g",
    "bootstrap_lower",
    "bootstrap_upper",
    "bootstrap_level",
    "rank_verdict",
    "verdicts_differ",
    "mann_whitney_u",
    "mann_whitney_p",
    "mann_whitney_method",
    "mann_whitney_p_holm",
    "p_improvement",
    "p_improvement_lower",
    "p_improvement_upper",
    "l_iqm",
    "l_iqm_lower",
    "l_iqm_upper",
    "g_iqm",
    "g_iqm_lower",
    "g_iqm_upper",
    "win_threshold",
    "l_win_share",
    "g_win_share",
    "d_lg_state",
    "d_lg_state_sem",
    "d_lg_action",
    "d_lg_action_sem",
    "r_star",
    "r_star_noise_draws",
    "l_regret",
    "g_regret",
    "regret_ratio",
    "l_truncated",
    "g_truncated",
    "fidelity",
];

pub fn kind_name(c: &Cell) -> String {
    serde_json::to_value(c.kind)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}

/// One row per cell of every analysis given; with hyper-parameter sets, a last column
/// `hyper` names the cell's set.
pub fn summary<'a>(analyses: impl IntoIterator<Item = &'a Analysis>) -> String {
    let analyses: Vec<&Analysis> = analyses.into_iter().collect();
    let sets = has_sets(&analyses);
    let mut t = Table::new(&header(SUMMARY_HEADER, sets));
    for (analysis, c) in cells(&analyses) {
        let kind = kind_name(c);
        let game = c.game.to_string();
        let (l_mean, l_sem) = (mean(&c.l_final), sem(&c.l_final));
        let (g_mean, g_sem) = (mean(&c.g_final), sem(&c.g_final));
        let exploration = c.exploration.as_ref();
        let test = |t: &Option<indoor_core::stats::TTest>| {
            [
                opt_n(t.map(|t| t.statistic)),
                opt_n(t.map(|t| t.df)),
                opt_n(t.map(|t| t.p_value)),
            ]
        };
        let [student_t, student_df, student_p] = test(&c.student);
        let [welch_t, welch_df, welch_p] = test(&c.welch);
        let [paired_t, paired_df, paired_p] = test(&c.paired);
        let regret = c.regret.as_ref();
        let mann_whitney_method = match c.mann_whitney.map(|t| t.method) {
            Some(MannWhitneyMethod::Exact) => "exact",
            Some(MannWhitneyMethod::Asymptotic) => "asymptotic",
            None => "",
        };
        let fields = vec![
            Field::Text(&c.comparison),
            Field::Text(&kind),
            Field::Text(&game),
            Field::Text(&c.layout),
            Field::Text(&c.target),
            Field::Text(&c.l_train),
            Field::Text(&c.g_train),
            Field::Text(&c.agent),
            Field::Flag(c.trivial),
            Field::Text(verdict_code(c.verdict)),
            Field::Count(c.n_l as u64),
            Field::Count(c.n_g as u64),
            Field::Count(c.n_paired as u64),
            Field::Number(l_mean),
            Field::Number(l_sem),
            Field::Number(g_mean),
            Field::Number(g_sem),
            Field::Number(g_mean - l_mean),
            student_t,
            student_df,
            student_p,
            Field::Number(c.p_holm),
            welch_t,
            welch_df,
            welch_p,
            paired_t,
            paired_df,
            paired_p,
            Field::Number(c.hedges_g),
            opt_n(c.bootstrap.map(|b| b.lower)),
            opt_n(c.bootstrap.map(|b| b.upper)),
            opt_n(c.bootstrap.map(|b| b.level)),
            Field::Text(verdict_code(c.rank_verdict)),
            Field::Flag(c.verdicts_differ),
            opt_n(c.mann_whitney.map(|t| t.u)),
            opt_n(c.mann_whitney.map(|t| t.p_value)),
            Field::Text(mann_whitney_method),
            Field::Number(c.p_holm_mann_whitney),
            opt_n(c.improvement.map(|b| b.estimate)),
            opt_n(c.improvement.map(|b| b.lower)),
            opt_n(c.improvement.map(|b| b.upper)),
            opt_n(c.l_iqm.map(|b| b.estimate)),
            opt_n(c.l_iqm.map(|b| b.lower)),
            opt_n(c.l_iqm.map(|b| b.upper)),
            opt_n(c.g_iqm.map(|b| b.estimate)),
            opt_n(c.g_iqm.map(|b| b.lower)),
            opt_n(c.g_iqm.map(|b| b.upper)),
            Field::Number(c.win_threshold),
            Field::Number(c.l_win_share),
            Field::Number(c.g_win_share),
            opt_n(exploration.map(|e| e.by_state.d_lg)),
            opt_n(exploration.map(|e| e.by_state.d_lg_sem)),
            opt_n(exploration.map(|e| e.by_action.d_lg)),
            opt_n(exploration.map(|e| e.by_action.d_lg_sem)),
            opt_n(regret.map(|r| r.r_star)),
            opt_n(regret.map(|r| r.noise_draws as f64)),
            opt_n(regret.map(|r| r.l_regret)),
            opt_n(regret.map(|r| r.g_regret)),
            opt_n(regret.map(|r| r.ratio)),
            Field::Count(c.l_truncated),
            Field::Count(c.g_truncated),
            Field::Text(&analysis.fidelity),
        ];
        t.row(&with_set(fields, analysis, sets));
    }
    t.finish()
}

pub const CURVES_HEADER: &[&str] = &[
    "comparison",
    "agent",
    "role",
    "target",
    "block",
    "episode",
    "mean",
    "sem",
    "n",
    "fidelity",
];

/// Long format: one row per (cell, role, block). `block` counts from 1; `episode` is the
/// number of training episodes before that test, block × train_episodes_per_block.
pub fn curves<'a>(sweep: &Sweep, analyses: impl IntoIterator<Item = &'a Analysis>) -> String {
    let analyses: Vec<&Analysis> = analyses.into_iter().collect();
    let sets = has_sets(&analyses);
    let per_block = sweep.protocol.train_episodes_per_block as u64;
    let mut t = Table::new(&header(CURVES_HEADER, sets));
    for (analysis, c) in cells(&analyses) {
        for (role, curve) in [("L", &c.l_curve), ("G", &c.g_curve)] {
            for (i, b) in curve.iter().enumerate() {
                let block = i as u64 + 1;
                let fields = vec![
                    Field::Text(&c.comparison),
                    Field::Text(&c.agent),
                    Field::Text(role),
                    Field::Text(&c.target),
                    Field::Count(block),
                    Field::Count(block * per_block),
                    Field::Number(b.mean),
                    Field::Number(b.sem),
                    Field::Count(b.n as u64),
                    Field::Text(&analysis.fidelity),
                ];
                t.row(&with_set(fields, analysis, sets));
            }
        }
    }
    t.finish()
}

pub const EXPLORATION_HEADER: &[&str] = &[
    "comparison",
    "agent",
    "measure",
    "p_lg",
    "p_l",
    "p_g",
    "d_lg",
    "d_lg_sem",
    "n_paired",
    "fidelity",
];

pub fn exploration<'a>(analyses: impl IntoIterator<Item = &'a Analysis>) -> String {
    let analyses: Vec<&Analysis> = analyses.into_iter().collect();
    let sets = has_sets(&analyses);
    let mut t = Table::new(&header(EXPLORATION_HEADER, sets));
    for (analysis, c) in cells(&analyses) {
        let Some(e) = &c.exploration else { continue };
        for (measure, cov) in [("by_state", &e.by_state), ("by_action", &e.by_action)] {
            let cov: &Coverage = cov;
            let fields = vec![
                Field::Text(&c.comparison),
                Field::Text(&c.agent),
                Field::Text(measure),
                Field::Number(cov.p_lg),
                Field::Number(cov.p_l),
                Field::Number(cov.p_g),
                Field::Number(cov.d_lg),
                Field::Number(cov.d_lg_sem),
                Field::Count(c.n_paired as u64),
                Field::Text(&analysis.fidelity),
            ];
            t.row(&with_set(fields, analysis, sets));
        }
    }
    t.finish()
}

/// Every cell of every analysis, with its analysis.
fn cells<'a>(analyses: &[&'a Analysis]) -> impl Iterator<Item = (&'a Analysis, &'a Cell)> {
    analyses
        .iter()
        .flat_map(|&a| a.cells.iter().map(move |c| (a, c)))
}

/// Whether the analyses are of a sweep with hyper-parameter sets: its tables then end in a
/// `hyper` column (a sweep without sets writes the tables it always wrote).
fn has_sets(analyses: &[&Analysis]) -> bool {
    analyses.iter().any(|a| a.hyper.is_some())
}

fn header<'h>(header: &[&'h str], sets: bool) -> Vec<&'h str> {
    let mut out = header.to_vec();
    if sets {
        out.push("hyper");
    }
    out
}

fn with_set<'a>(mut fields: Vec<Field<'a>>, analysis: &'a Analysis, sets: bool) -> Vec<Field<'a>> {
    if sets {
        fields.push(Field::Text(analysis.hyper.as_deref().unwrap_or("")));
    }
    fields
}

pub const CLAIMS_HEADER: &[&str] = &[
    "claim",
    "figure",
    "states",
    "fidelity",
    "status",
    "detail",
    "cells",
    "cells_meeting",
    "made_to_hold_by",
];

/// What claims.csv adds for a sweep with hyper-parameter sets: the reference set the status
/// is of, and how the claim fares across the sets of that variant set.
pub const CLAIMS_SETS_HEADER: &[&str] = &[
    "hyper",
    "sets_with_data",
    "holds_in",
    "partly_in",
    "robustness",
    "flipped_by",
];

/// One row per (claim, variant set); with hyper-parameter sets, the reference set's status
/// and the claim's robustness across the sets ([`CLAIMS_SETS_HEADER`]).
pub fn claims(sweep: &Sweep, rows: &[ClaimRow]) -> String {
    let reference = sweep
        .reference_hyper_set()
        .map(|i| sweep.hyper_sets[i].name.as_str());
    let mut header = CLAIMS_HEADER.to_vec();
    if reference.is_some() {
        header.extend(CLAIMS_SETS_HEADER);
    }
    let mut t = Table::new(&header);
    for row in rows {
        let made = row.made_to_hold_by.join(" ");
        for check in &row.checks {
            let mut fields = vec![
                Field::Text(&row.claim.id),
                Field::Text(&row.claim.figure),
                Field::Text(row.claim.statement.name()),
                Field::Text(&check.fidelity),
                Field::Text(check.status.name()),
                Field::Text(&check.detail),
                Field::Count(check.cells.len() as u64),
                Field::Count(check.meeting.len() as u64),
                Field::Text(&made),
            ];
            let robust = row.robustness.iter().find(|r| r.fidelity == check.fidelity);
            let flipped: String;
            if let (Some(reference), Some(r)) = (reference, robust) {
                flipped = r
                    .flips
                    .iter()
                    .map(|f| format!("{}:{}/{}", f.key, f.flips, f.pairs))
                    .collect::<Vec<_>>()
                    .join(" ");
                fields.extend([
                    Field::Text(reference),
                    Field::Count(r.sets_with_data as u64),
                    Field::Count(r.holds_in as u64),
                    Field::Count(r.partly_in as u64),
                    Field::Text(r.verdict.name()),
                    Field::Text(&flipped),
                ]);
            }
            t.row(&fields);
        }
    }
    t.finish()
}

/// robustness.csv (a sweep with hyper-parameter sets): one row per (claim, variant set,
/// hyper-parameter set), the claim's status there, with the set's values as columns.
pub fn robustness(sweep: &Sweep, rows: &[ClaimRow]) -> String {
    let mut header = vec!["claim", "fidelity", "hyper", "reference", "status"];
    header.extend(HyperKey::ALL.map(HyperKey::name));
    let reference = sweep.reference_hyper_set();
    let mut t = Table::new(&header);
    for row in rows {
        for r in &row.robustness {
            for (i, (set, status)) in sweep.hyper_sets.iter().zip(&r.statuses).enumerate() {
                let mut fields = vec![
                    Field::Text(&row.claim.id),
                    Field::Text(&r.fidelity),
                    Field::Text(&set.name),
                    Field::Flag(reference == Some(i)),
                    Field::Text(status.name()),
                ];
                fields.extend(HyperKey::ALL.map(|k| Field::Number(set.value(k))));
                t.row(&fields);
            }
        }
    }
    t.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_and_missing_numbers() {
        assert_eq!(
            quote("v3/random/0.1 vs G:v3/random/0"),
            "v3/random/0.1 vs G:v3/random/0"
        );
        assert_eq!(quote("a,b"), "\"a,b\"");
        assert_eq!(quote("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(quote("two\nlines"), "\"two\nlines\"");
        assert_eq!(number(f64::NAN), "");
        assert_eq!(number(f64::INFINITY), "");
        assert_eq!(number(0.1), "0.1");
        let mut t = Table::new(&["a", "b"]);
        t.row(&[Field::Text("x,y"), Field::Number(f64::NAN)]);
        assert_eq!(t.finish(), "a,b\r\n\"x,y\",\r\n");
    }
}
