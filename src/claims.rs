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
//!
//! A sweep with hyper-parameter sets is checked under each set, as a sweep of its own: the
//! claims table shows its reference set, and per variant set whether a claim is **robust**
//! (holds under every set), **fragile** (under some; the keys whose change alone flips it are
//! named) or **absent** (under none).

use serde::{Deserialize, Serialize};

use crate::analysis::{Analysis, Cell};
use crate::plan::{CellFilter, Claim, HyperKey, HyperSet, Statement, Sweep};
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
    /// One check per analysed variant set, in the sweep's order (of a sweep with
    /// hyper-parameter sets: under its reference set, [`Sweep::reference_hyper_set`]).
    pub checks: Vec<ClaimCheck>,
    /// When the claim does not hold in the exact model: the single-variant sets under which
    /// it holds (empty: none does, or the sweep ran no single-variant set).
    pub made_to_hold_by: Vec<String>,
    /// The same for sets under which it holds at least partly where exact fails.
    pub made_partly_by: Vec<String>,
    /// Of a sweep with hyper-parameter sets, per variant set: how the claim fares across the
    /// sets (empty without sets).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub robustness: Vec<Robustness>,
}

/// A claim across the hyper-parameter sets of one variant set.
#[derive(Debug, Clone, Serialize)]
pub struct Robustness {
    /// The variant set.
    pub fidelity: String,
    /// The claim's status under each hyper-parameter set, in the sweep's order of sets.
    pub statuses: Vec<Status>,
    /// The sets where the claim has data, and of those the sets where it holds, and where
    /// it holds partly.
    pub sets_with_data: usize,
    pub holds_in: usize,
    pub partly_in: usize,
    pub verdict: RobustnessVerdict,
    /// Per key the sets vary, the pairs of sets with data that differ in that key alone, and
    /// how many of them the claim holds in one of and not the other: a key that flips a
    /// claim is named by these (keys that flip none are left out).
    pub flips: Vec<KeyFlips>,
}

/// Whether a claim's verdict is a property of the worlds or of one choice of
/// hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobustnessVerdict {
    /// It holds under every set with data.
    Robust,
    /// It holds under some sets and not under others.
    Fragile,
    /// It holds under no set.
    Absent,
    /// No set has data.
    NoData,
}

impl RobustnessVerdict {
    pub fn name(self) -> &'static str {
        match self {
            RobustnessVerdict::Robust => "robust",
            RobustnessVerdict::Fragile => "fragile",
            RobustnessVerdict::Absent => "absent",
            RobustnessVerdict::NoData => "no data",
        }
    }
}

/// Pairs of sets that differ in one key alone, and of those the ones that flip a claim.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KeyFlips {
    /// The key as a set names it (`alpha`, `blocks`).
    pub key: String,
    pub flips: usize,
    pub pairs: usize,
}

impl Robustness {
    /// The claim's statuses under `sets` (the sweep's hyper-parameter sets, in order).
    fn of(fidelity: String, statuses: Vec<Status>, sets: &[HyperSet]) -> Robustness {
        let with_data = |i: usize| statuses[i] != Status::NoData;
        let holds = |i: usize| statuses[i] == Status::Holds;
        let sets_with_data = (0..statuses.len()).filter(|&i| with_data(i)).count();
        let holds_in = (0..statuses.len()).filter(|&i| holds(i)).count();
        let partly_in = statuses.iter().filter(|&&s| s == Status::Partly).count();
        let verdict = if sets_with_data == 0 {
            RobustnessVerdict::NoData
        } else if holds_in == sets_with_data {
            RobustnessVerdict::Robust
        } else if holds_in == 0 {
            RobustnessVerdict::Absent
        } else {
            RobustnessVerdict::Fragile
        };
        // Per key: the pairs of sets with data that differ in that key alone, and of those
        // the pairs the claim holds in one of and not the other.
        let mut counts = [(0usize, 0usize); HyperKey::ALL.len()];
        for i in 0..sets.len() {
            for j in i + 1..sets.len() {
                if !with_data(i) || !with_data(j) {
                    continue;
                }
                let mut differ = (0..HyperKey::ALL.len()).filter(|&k| {
                    sets[i].value(HyperKey::ALL[k]) != sets[j].value(HyperKey::ALL[k])
                });
                if let (Some(k), None) = (differ.next(), differ.next()) {
                    counts[k].0 += 1;
                    counts[k].1 += usize::from(holds(i) != holds(j));
                }
            }
        }
        let mut flips: Vec<KeyFlips> = HyperKey::ALL
            .into_iter()
            .zip(counts)
            .filter(|&(_, (_, flipped))| flipped > 0)
            .map(|(key, (pairs, flips))| KeyFlips {
                key: key.name().to_string(),
                flips,
                pairs,
            })
            .collect();
        // The key that flips the claim most often (in share of its pairs) first.
        flips.sort_by(|a, b| {
            let share = |f: &KeyFlips| f.flips as f64 / f.pairs as f64;
            share(b).total_cmp(&share(a))
        });
        Robustness {
            fidelity,
            statuses,
            sets_with_data,
            holds_in,
            partly_in,
            verdict,
            flips,
        }
    }

    /// The verdict in words: `fragile: holds in 47 of 180 sets; flipped by blocks (38 of 90
    /// pairs of sets that differ in it alone), alpha (12 of 144)`.
    pub fn summary(&self) -> String {
        let (k, n) = (self.holds_in, self.sets_with_data);
        match self.verdict {
            RobustnessVerdict::NoData => "no data: no hyper-parameter set has results".into(),
            RobustnessVerdict::Robust => format!("robust: holds in all {n} sets"),
            RobustnessVerdict::Absent if self.partly_in > 0 => format!(
                "absent: holds in none of {n} sets (partly in {})",
                self.partly_in
            ),
            RobustnessVerdict::Absent => format!("absent: holds in none of {n} sets"),
            RobustnessVerdict::Fragile if self.flips.is_empty() => format!(
                "fragile: holds in {k} of {n} sets; no change of one key alone flips it (the sets that differ in it differ in several keys)"
            ),
            RobustnessVerdict::Fragile => {
                let keys: Vec<String> = self
                    .flips
                    .iter()
                    .enumerate()
                    .map(|(i, f)| {
                        if i == 0 {
                            format!(
                                "{} ({} of {} pairs of sets that differ in it alone)",
                                f.key, f.flips, f.pairs
                            )
                        } else {
                            format!("{} ({} of {})", f.key, f.flips, f.pairs)
                        }
                    })
                    .collect();
                format!(
                    "fragile: holds in {k} of {n} sets; flipped by {}",
                    keys.join(", ")
                )
            }
        }
    }
}

/// Checks every claim of `sweep` against its analyses ([`crate::analysis::analyse_all`]: one
/// per variant set, and within each one per hyper-parameter set when the sweep names sets).
pub fn check_all(sweep: &Sweep, analyses: &[Analysis]) -> Vec<ClaimRow> {
    let reference = sweep
        .reference_hyper_set()
        .map(|i| sweep.hyper_sets[i].name.as_str());
    let reference_analyses: Vec<&Analysis> = analyses
        .iter()
        .filter(|a| a.hyper.as_deref() == reference)
        .collect();
    sweep
        .claims
        .iter()
        .map(|claim| {
            let checks: Vec<ClaimCheck> = reference_analyses
                .iter()
                .map(|a| check(claim, sweep, a))
                .collect();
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
            let robustness = if sweep.hyper_sets.is_empty() {
                Vec::new()
            } else {
                sweep
                    .fidelities
                    .iter()
                    .map(|f| {
                        let name = f.to_string();
                        let statuses = sweep
                            .hyper_sets
                            .iter()
                            .map(|set| {
                                analyses
                                    .iter()
                                    .find(|a| {
                                        a.fidelity == name
                                            && a.hyper.as_deref() == Some(set.name.as_str())
                                    })
                                    .map_or(Status::NoData, |a| check(claim, sweep, a).status)
                            })
                            .collect();
                        Robustness::of(name, statuses, &sweep.hyper_sets)
                    })
                    .collect()
            };
            ClaimRow {
                claim: claim.clone(),
                checks,
                made_to_hold_by,
                made_partly_by,
                robustness,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{HyperFile, HyperGridFile, resolve_hyper_sets};

    /// Four sets: α ∈ {0.05, 0.2} × blocks ∈ {10, 40}, the last key varying fastest.
    fn grid() -> Vec<HyperSet> {
        let grid = HyperGridFile {
            alpha: Some(vec![0.05, 0.2]),
            blocks: Some(vec![10, 40]),
            ..Default::default()
        };
        resolve_hyper_sets(&HyperFile::default(), 10, &[], Some(&grid)).unwrap()
    }

    #[test]
    fn a_claim_is_robust_fragile_or_absent_and_the_key_that_flips_it_is_named() {
        use Status::*;
        let sets = grid();
        let names: Vec<&str> = sets.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "alpha=0.05,blocks=10",
                "alpha=0.05,blocks=40",
                "alpha=0.2,blocks=10",
                "alpha=0.2,blocks=40"
            ]
        );
        // Fails only at α 0.05 and 40 blocks: each key flips one of its two pairs.
        let r = Robustness::of("exact".into(), vec![Holds, Fails, Holds, Holds], &sets);
        assert_eq!((r.holds_in, r.sets_with_data), (3, 4));
        assert_eq!(r.verdict, RobustnessVerdict::Fragile);
        let flips: Vec<(&str, usize, usize)> = r
            .flips
            .iter()
            .map(|f| (f.key.as_str(), f.flips, f.pairs))
            .collect();
        assert_eq!(flips, [("alpha", 1, 2), ("blocks", 1, 2)]);
        // Holds only with the longer training: blocks flips both of its pairs, α none.
        let r = Robustness::of("exact".into(), vec![Partly, Holds, Fails, Holds], &sets);
        assert_eq!(r.verdict, RobustnessVerdict::Fragile);
        assert_eq!(
            r.flips,
            [KeyFlips {
                key: "blocks".into(),
                flips: 2,
                pairs: 2
            }]
        );
        assert_eq!(
            r.summary(),
            "fragile: holds in 2 of 4 sets; flipped by blocks (2 of 2 pairs of sets that differ in it alone)"
        );
        // A set without data counts in no pair and in no share.
        let r = Robustness::of("exact".into(), vec![Holds, NoData, Holds, Holds], &sets);
        assert_eq!(r.verdict, RobustnessVerdict::Robust);
        assert_eq!(r.summary(), "robust: holds in all 3 sets");
        let r = Robustness::of("exact".into(), vec![Fails, Partly, Fails, NoData], &sets);
        assert_eq!(r.verdict, RobustnessVerdict::Absent);
        assert!(r.flips.is_empty());
        assert_eq!(r.partly_in, 1);
        assert_eq!(r.summary(), "absent: holds in none of 3 sets (partly in 1)");
        let r = Robustness::of("exact".into(), vec![NoData; 4], &sets);
        assert_eq!(r.verdict, RobustnessVerdict::NoData);
    }
}
