//! From a sweep's results to the paper's numbers (SPEC 6): per comparison and agent type
//! the L and G curves, the final-point tests and verdict, exploration overlap (D_LG),
//! regret against the DP optimum; across comparisons the Holm adjustment, D_LG by verdict
//! and the Spearman correlation between D_LG and R_G - R_L per game.
//!
//! Pure: it takes the sweep and the runs' results in memory and rebuilds the MDPs it needs.
//!
//! Here: the analysis and its entry points; `records` (what a run and a cell hold, its
//! exploration included),
//! `exploration` (coverage grids and D_LG), `models` (the MDPs and matchings, built once),
//! `cell` (one comparison and agent type), `wins` (when a seed won its final block),
//! `optimal` (R*).

mod cell;
mod exploration;
mod models;
mod optimal;
mod records;
mod wins;

pub use optimal::{OptimalReturn, OptimalReturns};
pub use records::{
    Cell, Coverage, Exploration, GameCorrelation, GameVerdictGroups, Grid, Regret, RunRecord,
    VerdictGroups,
};
pub use wins::win_threshold;

use std::collections::HashMap;

use rayon::prelude::*;

use cell::cell;
use models::Models;
use optimal::{StarKey, r_stars, star_key};

use serde::Serialize;

use crate::agents::AgentSpec;
use crate::fidelity::Fidelity;
use crate::games::GameError;
use crate::layout::GameKind;
use crate::plan::{Comparison, Sweep};
use crate::stats::{self, MeanSem, Verdict};

/// Why a sweep's runs cannot be analysed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error(transparent)]
    Game(#[from] GameError),
    #[error(transparent)]
    Record(#[from] RecordMismatch),
}

/// A run whose sets of visited states and taken rows do not fit its training MDP: read from a
/// store written by another program, or edited with its checksums made again (the store
/// checks a set's length against the largest MDP only; the analysis knows the exact one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the run of seed {seed} of {agent} trained on {train}: its {what} set has {found} entries, but its training MDP has {expected}; the results are corrupted"
)]
pub struct RecordMismatch {
    pub train: String,
    pub agent: String,
    pub seed: u64,
    /// "visited-state" or "taken-row".
    pub what: &'static str,
    pub found: usize,
    pub expected: usize,
}

/// Checks that every run's visit sets are as long as its training MDP's states and rows.
fn check_sets(runs: &[&RunRecord], train: &crate::mdp::Mdp) -> Result<(), RecordMismatch> {
    for r in runs {
        for (what, found, expected) in [
            ("visited-state", r.visited_states.len, train.n_states()),
            ("taken-row", r.taken_rows.len, train.n_rows()),
        ] {
            if found != expected {
                return Err(RecordMismatch {
                    train: r.train.clone(),
                    agent: r.agent.clone(),
                    seed: r.seed,
                    what,
                    found,
                    expected,
                });
            }
        }
    }
    Ok(())
}

/// The analysis of one variant set of a sweep (and of one hyper-parameter set, with sets).
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    /// The variant set (canonical name, as the sweep file names it: `exact`, `authors`, ...).
    pub fidelity: String,
    /// The hyper-parameter set, when the sweep names sets (absent from the JSON otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hyper: Option<String>,
    pub cells: Vec<Cell>,
    pub d_lg_by_verdict: VerdictGroups,
    pub d_lg_by_verdict_per_game: Vec<GameVerdictGroups>,
    pub correlations: Vec<GameCorrelation>,
    pub regret_noise_draws: usize,
    pub bootstrap_seed: u64,
}

/// Options of the analysis.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// δ draws (the first seeds' draws) R* of a noisy target is averaged over.
    pub regret_noise_draws: usize,
    pub bootstrap_seed: u64,
    pub bootstrap_resamples: usize,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            regret_noise_draws: 2,
            bootstrap_seed: 20250,
            bootstrap_resamples: 2000,
        }
    }
}

/// The variants of `fidelity` that act on the runs of comparison `c` with `agent`.
pub(super) fn effective(fidelity: Fidelity, c: &Comparison, agent: &AgentSpec) -> Fidelity {
    fidelity.effective(c.target.game(), agent.algorithm)
}

/// Analyses the sweep once per variant set it ran and, within each, once per
/// hyper-parameter set (one analysis per variant set without sets), in the sweep's order.
pub fn analyse_all(
    sweep: &Sweep,
    runs: &[RunRecord],
    options: Options,
) -> Result<Vec<Analysis>, AnalysisError> {
    analyse_all_with(sweep, runs, options, &OptimalReturns::default())
}

/// [`analyse_all`] with R* values computed beforehand ([`OptimalReturns::of_sweep`]).
pub fn analyse_all_with(
    sweep: &Sweep,
    runs: &[RunRecord],
    options: Options,
    known: &OptimalReturns,
) -> Result<Vec<Analysis>, AnalysisError> {
    let mut out = Vec::new();
    for &f in &sweep.fidelities {
        out.extend(analyse_sets_with(sweep, f, runs, options, known)?);
    }
    Ok(out)
}

/// Analyses every comparison × agent type of the sweep under the variant set `fidelity`,
/// from the runs present (a partial sweep gives cells with fewer seeds). A cell's runs are
/// those whose effective set is what `fidelity` reduces to on the cell's game and agent.
/// Of a sweep with hyper-parameter sets, the analysis of its reference set
/// ([`Sweep::reference_hyper_set`]; [`analyse_sets_with`] gives every set's).
pub fn analyse(
    sweep: &Sweep,
    fidelity: Fidelity,
    runs: &[RunRecord],
    options: Options,
) -> Result<Analysis, AnalysisError> {
    analyse_with(sweep, fidelity, runs, options, &OptimalReturns::default())
}

/// [`analyse`], taking R* from `known` where it holds it.
pub fn analyse_with(
    sweep: &Sweep,
    fidelity: Fidelity,
    runs: &[RunRecord],
    options: Options,
    known: &OptimalReturns,
) -> Result<Analysis, AnalysisError> {
    let mut sets = analyse_sets_with(sweep, fidelity, runs, options, known)?;
    Ok(sets.swap_remove(sweep.reference_hyper_set().unwrap_or(0)))
}

/// The analyses of `fidelity`, one per hyper-parameter set of the sweep (one without sets),
/// in the sweep's order of sets.
pub fn analyse_sets_with(
    sweep: &Sweep,
    fidelity: Fidelity,
    runs: &[RunRecord],
    options: Options,
    known: &OptimalReturns,
) -> Result<Vec<Analysis>, AnalysisError> {
    let all = vec![(0..sweep.comparisons.len()).collect()];
    analyse_in_groups(
        sweep,
        fidelity,
        options,
        || Ok(known),
        &all,
        |_| Ok::<_, AnalysisError>(std::borrow::Cow::Borrowed(runs)),
    )
}

/// The comparisons of a sweep grouped by the layouts their L and G train on, in the order of
/// the first comparison of each group: `(layouts, comparison indices)`. A group's cells need
/// only the runs of its layouts (a store's jobs are by layout), so a large sweep can be
/// analysed one group at a time ([`analyse_in_groups`]).
pub fn layout_groups(sweep: &Sweep) -> Vec<(Vec<String>, Vec<usize>)> {
    let mut groups: Vec<(Vec<String>, Vec<usize>)> = Vec::new();
    for (i, c) in sweep.comparisons.iter().enumerate() {
        let mut layouts = vec![
            c.l_train.layout_name().to_string(),
            c.g_train.layout_name().to_string(),
        ];
        layouts.sort();
        layouts.dedup();
        match groups.iter_mut().find(|(l, _)| *l == layouts) {
            Some((_, members)) => members.push(i),
            None => groups.push((layouts, vec![i])),
        }
    }
    groups
}

/// [`analyse_sets_with`], reading the runs group by group: `groups` partitions the
/// comparisons (e.g. [`layout_groups`]), and `runs_of(g)` gives (at least) the runs the
/// comparisons of group `g` train on. Only one group's runs are held at a time, read once for
/// every hyper-parameter set; the analyses are the same as of all runs at once. `known` gives
/// the R* known beforehand; it is asked for once, after every cell was computed, so that R*
/// may be computed meanwhile elsewhere (the report does it on another thread while it reads
/// the store).
///
/// A hyper-parameter set is analysed as a sweep of its own: its cells, its Holm family, its
/// D_LG groups and correlations. Only the reference set's cells keep their exploration grids
/// (the report draws them for that set alone): a grid is a value per state and action, and a
/// sweep of many sets would hold thousands.
pub fn analyse_in_groups<'r, 'k, E: From<GameError> + From<RecordMismatch>>(
    sweep: &Sweep,
    fidelity: Fidelity,
    options: Options,
    known: impl FnOnce() -> Result<&'k OptimalReturns, E>,
    groups: &[Vec<usize>],
    mut runs_of: impl FnMut(usize) -> Result<std::borrow::Cow<'r, [RunRecord]>, E>,
) -> Result<Vec<Analysis>, E> {
    let models = Models::new(sweep, fidelity)?;
    // Cells are independent of each other until the Holm adjustment, and R* depends only on
    // the target: both are computed on every core. Each value is computed exactly as in
    // sequence and put in its place, so the analysis is the same on any number of cores.
    let n_agents = sweep.agents.len();
    let pairs: Vec<(&Comparison, &AgentSpec)> = sweep
        .comparisons
        .iter()
        .flat_map(|c| sweep.agents.iter().map(move |a| (c, a)))
        .collect();
    // Per set and agent type, the set its runs are stored under.
    let stored = sweep.stored_hyper_sets();
    let reference = sweep.reference_hyper_set().unwrap_or(0);
    let mut slots: Vec<Vec<Option<Cell>>> = vec![vec![None; pairs.len()]; stored.len()];
    for (g, members) in groups.iter().enumerate() {
        let runs = runs_of(g)?;
        type Key<'a> = (&'a str, &'a str, Fidelity, Option<&'a str>);
        let mut by_training: HashMap<Key, Vec<&RunRecord>> = HashMap::new();
        for r in runs.iter() {
            by_training
                .entry((
                    r.train.as_str(),
                    r.agent.as_str(),
                    r.fidelity,
                    r.hyper.as_deref(),
                ))
                .or_default()
                .push(r);
        }
        for list in by_training.values_mut() {
            list.sort_by_key(|r| r.seed);
        }
        let mine: Vec<(usize, usize)> = (0..stored.len())
            .flat_map(|set| {
                members
                    .iter()
                    .flat_map(move |&c| (0..n_agents).map(move |a| (set, c * n_agents + a)))
            })
            .collect();
        let empty = Vec::new();
        let done: Vec<Cell> = mine
            .par_iter()
            .map(|&(set, i)| -> Result<Cell, RecordMismatch> {
                let (c, agent) = pairs[i];
                let name = agent.name();
                let hyper = stored[set][i % n_agents].as_deref();
                let eff = effective(fidelity, c, agent);
                let (l_name, g_name) = (c.l_train.name(), c.g_train.name());
                let l = by_training
                    .get(&(l_name.as_str(), name, eff, hyper))
                    .unwrap_or(&empty);
                let g = by_training
                    .get(&(g_name.as_str(), name, eff, hyper))
                    .unwrap_or(&empty);
                check_sets(l, models.get(&c.l_train, eff))?;
                check_sets(g, models.get(&c.g_train, eff))?;
                let mut cell = cell(sweep, c, name, eff, l, g, &models, options);
                if set != reference
                    && let Some(e) = cell.exploration.as_mut()
                {
                    e.grid.cells = Vec::new();
                }
                Ok(cell)
            })
            .collect::<Result<_, _>>()?;
        for ((set, i), cell) in mine.into_iter().zip(done) {
            slots[set][i] = Some(cell);
        }
    }
    let sets: Vec<Vec<Cell>> = slots
        .into_iter()
        .map(|cells| {
            cells
                .into_iter()
                .map(|c| c.expect("the groups cover every comparison"))
                .collect()
        })
        .collect();
    // R* of every target a cell with both curves needs and `known` does not hold, once for
    // every set (R* is the target's, whatever trains on it).
    let known = known()?;
    let mut needed: Vec<(StarKey, (&Comparison, Fidelity))> = Vec::new();
    for (i, &(c, agent)) in pairs.iter().enumerate() {
        let key = star_key(fidelity, c, agent, options.regret_noise_draws);
        if sets
            .iter()
            .any(|cells| !cells[i].l_curve.is_empty() && !cells[i].g_curve.is_empty())
            && !known.values.contains_key(&key)
            && !needed.iter().any(|(k, _)| *k == key)
        {
            needed.push((key, (c, effective(fidelity, c, agent))));
        }
    }
    let targets: Vec<(&Comparison, Fidelity)> = needed.iter().map(|(_, t)| *t).collect();
    let stars = r_stars(sweep, &targets, &models, options.regret_noise_draws);
    let computed: HashMap<&StarKey, (f64, usize)> =
        needed.iter().map(|(k, _)| k).zip(stars).collect();
    let r_star_of = |key: &StarKey| known.values.get(key).or(computed.get(key)).copied();
    let names: Vec<Option<String>> = if sweep.hyper_sets.is_empty() {
        vec![None]
    } else {
        sweep
            .hyper_sets
            .iter()
            .map(|s| Some(s.name.clone()))
            .collect()
    };
    Ok(sets
        .into_iter()
        .zip(names)
        .map(|(cells, hyper)| {
            finish(fidelity, hyper, cells, &pairs, options, |c, agent| {
                r_star_of(&star_key(fidelity, c, agent, options.regret_noise_draws))
                    .expect("computed above when not known")
            })
        })
        .collect())
}

/// One set's analysis from its cells: regret against R*, the Holm adjustment across its
/// non-trivial cells, its verdicts, the D_LG groups and correlations.
fn finish(
    fidelity: Fidelity,
    hyper: Option<String>,
    mut cells: Vec<Cell>,
    pairs: &[(&Comparison, &AgentSpec)],
    options: Options,
    r_star_of: impl Fn(&Comparison, &AgentSpec) -> (f64, usize),
) -> Analysis {
    for (&(c, agent), cell) in pairs.iter().zip(&mut cells) {
        if cell.l_curve.is_empty() || cell.g_curve.is_empty() {
            continue;
        }
        let (r_star, draws) = r_star_of(c, agent);
        let regret = |curve: &[MeanSem]| curve.iter().map(|b| r_star - b.mean).sum::<f64>();
        let (lr, gr) = (regret(&cell.l_curve), regret(&cell.g_curve));
        cell.regret = Some(Regret {
            r_star,
            noise_draws: draws,
            l_regret: lr,
            g_regret: gr,
            ratio: lr / gr,
        });
    }
    // Holm across the non-trivial cells that have a p-value.
    let idx: Vec<usize> = (0..cells.len()).filter(|&i| !cells[i].trivial).collect();
    let ps: Vec<f64> = idx
        .iter()
        .map(|&i| cells[i].student.as_ref().map_or(f64::NAN, |t| t.p_value))
        .collect();
    let adjusted = stats::holm_adjust(&ps).unwrap_or_else(|_| vec![f64::NAN; ps.len()]);
    // The Mann–Whitney p-values, adjusted across the same family.
    let rank_ps: Vec<f64> = idx
        .iter()
        .map(|&i| cells[i].mann_whitney.map_or(f64::NAN, |t| t.p_value))
        .collect();
    let rank_adjusted =
        stats::holm_adjust(&rank_ps).unwrap_or_else(|_| vec![f64::NAN; rank_ps.len()]);
    for ((&i, &p), &rank_p) in idx.iter().zip(&adjusted).zip(&rank_adjusted) {
        let c = &mut cells[i];
        c.p_holm = p;
        c.verdict = if c.g_final.is_empty() || c.l_final.is_empty() {
            Verdict::Undetermined
        } else {
            stats::verdict(&c.g_final, &c.l_final, p, stats::ALPHA).unwrap_or(Verdict::Undetermined)
        };
        c.p_holm_mann_whitney = rank_p;
        let improvement = c.improvement.map_or(f64::NAN, |ci| ci.estimate);
        c.rank_verdict =
            stats::rank_verdict(improvement, rank_p, stats::ALPHA).unwrap_or(Verdict::Undetermined);
        c.verdicts_differ = c.rank_verdict != c.verdict;
    }
    let d_lg = |c: &Cell| c.exploration.as_ref().map(|e| e.by_state.d_lg);
    let live: Vec<&Cell> = cells
        .iter()
        .filter(|c| !c.trivial && d_lg(c).is_some())
        .collect();
    let g_better: Vec<f64> = live
        .iter()
        .filter(|c| c.verdict == Verdict::GBetter)
        .filter_map(|c| d_lg(c))
        .collect();
    let others: Vec<f64> = live
        .iter()
        .filter(|c| c.verdict != Verdict::GBetter)
        .filter_map(|c| d_lg(c))
        .collect();
    let test = stats::student_t_test(&g_better, &others).ok();
    let mut per_game = Vec::new();
    for game in [GameKind::Pacman, GameKind::Pong, GameKind::Breakout] {
        let of = |v: Verdict| -> Vec<f64> {
            live.iter()
                .filter(|c| c.game == game && c.verdict == v)
                .filter_map(|c| d_lg(c))
                .collect()
        };
        let (g_better, l_better) = (of(Verdict::GBetter), of(Verdict::LBetter));
        if g_better.is_empty() && l_better.is_empty() {
            continue;
        }
        let test = stats::student_t_test(&g_better, &l_better).ok();
        per_game.push(GameVerdictGroups {
            game,
            g_better_d_lg: g_better,
            l_better_d_lg: l_better,
            test,
        });
    }
    let mut correlations = Vec::new();
    for game in [GameKind::Pacman, GameKind::Pong, GameKind::Breakout] {
        let mine: Vec<&&Cell> = live.iter().filter(|c| c.game == game).collect();
        if mine.is_empty() {
            continue;
        }
        let x: Vec<f64> = mine.iter().filter_map(|c| d_lg(c)).collect();
        let y: Vec<f64> = mine
            .iter()
            .map(|c| stats::mean_or_nan(&c.g_final) - stats::mean_or_nan(&c.l_final))
            .collect();
        correlations.push(GameCorrelation {
            game,
            spearman: stats::spearman(&x, &y).ok(),
            n: x.len(),
        });
    }
    Analysis {
        fidelity: fidelity.to_string(),
        hyper,
        cells,
        d_lg_by_verdict_per_game: per_game,
        d_lg_by_verdict: VerdictGroups {
            g_better_d_lg: g_better,
            others_d_lg: others,
            test,
        },
        correlations,
        regret_noise_draws: options.regret_noise_draws,
        bootstrap_seed: options.bootstrap_seed,
    }
}
