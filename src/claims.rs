//! The paper's claims, checked against a sweep's results.
//!
//! A sweep file may declare claims (`[[claim]]`): an id, the paper's words and where they are
//! (figure or section), what the claim states, and which cells it covers. The report shows,
//! for every variant set the sweep ran, whether each claim **holds**, holds **partly** or
//! **fails** there, and the cells behind the answer; for ablation sweeps, which single variant
//! makes a claim hold that fails in the exact model.
//!
//! What a claim can state (`states = ...`):
//!
//! | `states` | a covered cell meets it when | holds | partly | fails |
//! |---|---|---|---|---|
//! | `G>L` | its verdict is G > L | every covered cell meets it | some do | none does |
//! | `G>=L` | its verdict is G > L or no difference | every cell | some | none |
//! | `L>G` | its verdict is L > G | every cell | some | none |
//! | `dlg-higher-when-l-better` | (over the covered cells) mean D_LG of the L > G cells above that of the G > L cells | higher, Student t-test p < `alpha` (0.05) | higher, not significant | not higher |
//! | `spearman-positive` | (over the covered cells) Spearman ρ between D_LG and R_G − R_L | ρ > 0, p < `alpha` (0.005) | ρ > 0, p ≥ `alpha` | ρ ≤ 0 |
//!
//! Verdicts are the report's (Student t-test at the final block, Holm-adjusted within the
//! variant set, level 0.05). Cells with no data (a partial sweep) are left out; a claim with
//! no covered cell that has data is **no data**. D_LG is the paper's state coverage count.

use serde::{Deserialize, Serialize};

use crate::analysis::{Analysis, Cell};
use crate::plan::{CellFilter, Claim, Statement, Sweep};
use crate::stats::{self, Verdict, mean_or_nan as mean};

/// How a claim fares in one variant set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    Holds,
    Partly,
    Fails,
    NoData,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Holds => "holds",
            Status::Partly => "partly",
            Status::Fails => "fails",
            Status::NoData => "no data",
        }
    }
}

/// A claim checked against one variant set's analysis.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimCheck {
    pub id: String,
    /// The variant set (its canonical name).
    pub fidelity: String,
    pub status: Status,
    /// What was found, in words (`7 of 12 cells G > L`, `ρ = 0.31, p = 0.02, n = 40`).
    pub detail: String,
    /// The covered cells with data: indices into that analysis's `cells`.
    pub cells: Vec<usize>,
    /// Of those, the cells that meet a verdict statement (empty for D_LG and Spearman).
    pub meeting: Vec<usize>,
}

/// Does `cell` (of `sweep`) fall under `filter`?
fn covers(filter: &CellFilter, sweep: &Sweep, cell: &Cell) -> bool {
    let Some(c) = sweep.comparisons.iter().find(|c| c.name == cell.comparison) else {
        return false;
    };
    let within = |list_empty: bool, hit: bool| list_empty || hit;
    within(
        filter.games.is_empty(),
        filter.games.contains(&c.target.game()),
    ) && within(filter.kinds.is_empty(), filter.kinds.contains(&c.kind))
        && within(
            filter.layouts.is_empty(),
            filter.layouts.iter().any(|l| l == c.target.layout_name()),
        )
        && within(
            filter.dynamics.is_empty(),
            filter.dynamics.contains(&c.target.dynamics()),
        )
        && within(
            filter.sigmas.is_empty(),
            filter.sigmas.contains(&c.target.sigma()),
        )
        && within(
            filter.g_dynamics.is_empty(),
            filter.g_dynamics.contains(&c.g_train.dynamics()),
        )
        && within(
            filter.agents.is_empty(),
            filter.agents.contains(&cell.agent),
        )
}

fn has_data(cell: &Cell) -> bool {
    !cell.l_final.is_empty() && !cell.g_final.is_empty()
}

fn d_lg(cell: &Cell) -> Option<f64> {
    cell.exploration.as_ref().map(|e| e.by_state.d_lg)
}

/// Checks `claim` against the analysis of one variant set of `sweep`.
pub fn check(claim: &Claim, sweep: &Sweep, analysis: &Analysis) -> ClaimCheck {
    let cells: Vec<usize> = (0..analysis.cells.len())
        .filter(|&i| {
            let c = &analysis.cells[i];
            !c.trivial && has_data(c) && covers(&claim.cells, sweep, c)
        })
        .collect();
    let of = |status, detail: String, meeting: Vec<usize>| ClaimCheck {
        id: claim.id.clone(),
        fidelity: analysis.fidelity.clone(),
        status,
        detail,
        cells: cells.clone(),
        meeting,
    };
    if cells.is_empty() {
        return of(Status::NoData, "no covered cell has results".into(), vec![]);
    }
    let verdict = |i: &usize| analysis.cells[*i].verdict;
    match claim.statement {
        Statement::GBetter | Statement::GAtLeast | Statement::LBetter => {
            let meets = |v: Verdict| match claim.statement {
                Statement::GBetter => v == Verdict::GBetter,
                Statement::GAtLeast => matches!(v, Verdict::GBetter | Verdict::NoDifference),
                _ => v == Verdict::LBetter,
            };
            let meeting: Vec<usize> = cells
                .iter()
                .copied()
                .filter(|i| meets(verdict(i)))
                .collect();
            let count = |v: Verdict| cells.iter().filter(|i| verdict(i) == v).count();
            let detail = format!(
                "{} of {} cells meet {} (G > L {}, L > G {}, no difference {})",
                meeting.len(),
                cells.len(),
                claim.statement.name(),
                count(Verdict::GBetter),
                count(Verdict::LBetter),
                count(Verdict::NoDifference),
            );
            let status = if meeting.len() == cells.len() {
                Status::Holds
            } else if meeting.is_empty() {
                Status::Fails
            } else {
                Status::Partly
            };
            of(status, detail, meeting)
        }
        Statement::DlgHigherWhenLBetter => {
            let group = |v: Verdict| -> Vec<f64> {
                cells
                    .iter()
                    .filter(|i| verdict(i) == v)
                    .filter_map(|&i| d_lg(&analysis.cells[i]))
                    .collect()
            };
            let (l_better, g_better) = (group(Verdict::LBetter), group(Verdict::GBetter));
            if l_better.is_empty() || g_better.is_empty() {
                return of(
                    Status::NoData,
                    format!(
                        "needs cells of both verdicts: {} with L > G, {} with G > L",
                        l_better.len(),
                        g_better.len()
                    ),
                    vec![],
                );
            }
            let (ml, mg) = (mean(&l_better), mean(&g_better));
            let p = stats::student_t_test(&l_better, &g_better)
                .map(|t| t.p_value)
                .unwrap_or(f64::NAN);
            let detail = format!(
                "mean D_LG {ml:.1} % where L > G (n {}) vs {mg:.1} % where G > L (n {}), t-test p = {}",
                l_better.len(),
                g_better.len(),
                format_p(p)
            );
            let status = if ml > mg && p < claim.alpha {
                Status::Holds
            } else if ml > mg {
                Status::Partly
            } else {
                Status::Fails
            };
            of(status, detail, vec![])
        }
        Statement::SpearmanPositive => {
            let pairs: Vec<(f64, f64)> = cells
                .iter()
                .filter_map(|&i| {
                    let c = &analysis.cells[i];
                    Some((d_lg(c)?, mean(&c.g_final) - mean(&c.l_final)))
                })
                .collect();
            let (x, y): (Vec<f64>, Vec<f64>) = pairs.into_iter().unzip();
            match stats::spearman(&x, &y) {
                Ok(s) if s.rho.is_finite() => {
                    let detail = format!(
                        "Spearman ρ(D_LG, R_G − R_L) = {:.2}, p = {}, n = {}",
                        s.rho,
                        format_p(s.p_value),
                        s.n
                    );
                    let status = if s.rho > 0.0 && s.p_value < claim.alpha {
                        Status::Holds
                    } else if s.rho > 0.0 {
                        Status::Partly
                    } else {
                        Status::Fails
                    };
                    of(status, detail, vec![])
                }
                _ => of(
                    Status::NoData,
                    format!("no correlation can be computed from {} cells", x.len()),
                    vec![],
                ),
            }
        }
    }
}

fn format_p(p: f64) -> String {
    if !p.is_finite() {
        "n/a".into()
    } else if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.4}")
    }
}

/// A claim across the variant sets of a sweep, with what explains a change.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimRow {
    pub claim: Claim,
    /// One check per analysed variant set, in the sweep's order.
    pub checks: Vec<ClaimCheck>,
    /// When the claim does not hold in the exact model: the single-variant sets under which
    /// it holds (empty: none does, or the sweep ran no single-variant set).
    pub made_to_hold_by: Vec<String>,
    /// The same for sets under which it holds at least partly where exact fails.
    pub made_partly_by: Vec<String>,
}

/// Checks every claim of `sweep` against the analyses of its variant sets (one per set).
pub fn check_all(sweep: &Sweep, analyses: &[Analysis]) -> Vec<ClaimRow> {
    sweep
        .claims
        .iter()
        .map(|claim| {
            let checks: Vec<ClaimCheck> = analyses.iter().map(|a| check(claim, sweep, a)).collect();
            let exact = checks
                .iter()
                .find(|c| c.fidelity == "exact")
                .map(|c| c.status);
            let single = |c: &&ClaimCheck| {
                sweep
                    .fidelities
                    .iter()
                    .any(|f| f.to_string() == c.fidelity && f.variants().count() == 1)
            };
            let (mut made_to_hold_by, mut made_partly_by) = (Vec::new(), Vec::new());
            if matches!(exact, Some(Status::Fails | Status::Partly)) {
                for c in checks.iter().filter(single) {
                    if c.status == Status::Holds {
                        made_to_hold_by.push(c.fidelity.clone());
                    } else if c.status == Status::Partly && exact == Some(Status::Fails) {
                        made_partly_by.push(c.fidelity.clone());
                    }
                }
            }
            ClaimRow {
                claim: claim.clone(),
                checks,
                made_to_hold_by,
                made_partly_by,
            }
        })
        .collect()
}
