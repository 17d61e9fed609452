//! Exploration: which states and rows L and G visited, their overlap (D_LG), and the
//! coverage grids of the report.

use super::models::Models;
use super::records::{Coverage, Exploration, Grid, RunRecord};

use crate::agents::BitSet;
use crate::fidelity::Fidelity;
use crate::plan::Comparison;
use crate::stats;

/// L's and G's visited sets mapped into the target MDP's rows, per paired seed.
pub(super) fn exploration(
    c: &Comparison,
    eff: Fidelity,
    pairs: &[(&RunRecord, &RunRecord)],
    models: &Models,
) -> Exploration {
    let target = models.get(&c.target, eff);
    let maps =
        [&c.l_train, &c.g_train].map(|w| &models.matches[&(c.target.mdp_key(eff), w.mdp_key(eff))]);
    // Whether a run is numbered as the target (the noise comparisons): its sets need no map.
    let own = |side: usize, r: &RunRecord| {
        maps[side].identity
            && r.visited_states.len == target.n_states()
            && r.taken_rows.len == target.n_rows()
    };
    let rows_of = |side: usize, r: &RunRecord| -> (BitSet, BitSet) {
        let m = maps[side];
        let mut by_state = BitSet::new(target.n_rows());
        if own(side, r) {
            // The same sets as the general case below, without a lookup per state and row.
            for (w, &word) in r.visited_states.words.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let s = w * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    for row in target.rows(s) {
                        by_state.insert(row);
                    }
                }
            }
            return (by_state, r.taken_rows.clone());
        }
        let mut by_action = BitSet::new(target.n_rows());
        for (s, state) in m.states.iter().enumerate() {
            if state.is_some_and(|t| r.visited_states.contains(t as usize)) {
                for row in target.rows(s) {
                    by_state.insert(row);
                }
            }
            for row in target.rows(s) {
                if m.rows[row].is_some_and(|t| r.taken_rows.contains(t as usize)) {
                    by_action.insert(row);
                }
            }
        }
        (by_state, by_action)
    };
    // Where both runs are numbered as the target, the rows met by state are the rows of the
    // states met, which are disjoint ranges: their counts are the states' row counts summed
    // over the visited sets, with no set of rows built.
    let rows_per_state: Vec<usize> = (0..target.n_states())
        .map(|s| target.rows(s).len())
        .collect();
    let mut per_seed: Vec<[(f64, f64, f64); 2]> = Vec::new();
    let mut grid = None;
    for (l, g) in pairs {
        if grid.is_some() && own(0, l) && own(1, g) {
            per_seed.push([
                weighted_overlap(&l.visited_states, &g.visited_states, &rows_per_state),
                overlap(&l.taken_rows, &g.taken_rows),
            ]);
            continue;
        }
        let (ls, la) = rows_of(0, l);
        let (gs, ga) = rows_of(1, g);
        per_seed.push([overlap(&ls, &gs), overlap(&la, &ga)]);
        if grid.is_none() {
            let mut cells = Vec::new();
            for s in 0..target.n_states() {
                for row in target.rows(s) {
                    let code = match (ls.contains(row), gs.contains(row)) {
                        (true, true) => 1,
                        (true, false) => 2,
                        (false, true) => 3,
                        (false, false) => continue,
                    };
                    cells.push((s as u32, target.row_action[row], code));
                }
            }
            let names = target.game.action_names();
            grid = Some(Grid {
                seed: l.seed,
                n_states: target.n_states(),
                n_actions: names.len(),
                action_names: names.iter().map(|n| n.to_string()).collect(),
                cells,
            });
        }
    }
    let coverage = |k: usize| {
        let d: Vec<f64> = per_seed.iter().map(|p| p[k].1 + p[k].2).collect();
        let m = |f: fn(&(f64, f64, f64)) -> f64| {
            stats::mean_or_nan(&per_seed.iter().map(|p| f(&p[k])).collect::<Vec<_>>())
        };
        Coverage {
            p_lg: m(|x| x.0),
            p_l: m(|x| x.1),
            p_g: m(|x| x.2),
            d_lg: stats::mean_or_nan(&d),
            d_lg_sem: stats::sem(&d).unwrap_or(f64::NAN),
            per_seed_d_lg: d,
        }
    };
    Exploration {
        by_state: coverage(0),
        by_action: coverage(1),
        grid: grid.expect("at least one pair"),
    }
}

/// (P_LG, P_L, P_G) in percent of the pairs met by either.
fn overlap(l: &BitSet, g: &BitSet) -> (f64, f64, f64) {
    let (mut both, mut only_l, mut only_g) = (0usize, 0usize, 0usize);
    for (a, b) in l.words.iter().zip(&g.words) {
        both += (a & b).count_ones() as usize;
        only_l += (a & !b).count_ones() as usize;
        only_g += (!a & b).count_ones() as usize;
    }
    percentages(both, only_l, only_g)
}

/// [`overlap`] of the sets of rows of the states in `l` and `g`, state s having
/// `weight[s]` rows (rows of distinct states are distinct): the same counts.
fn weighted_overlap(l: &BitSet, g: &BitSet, weight: &[usize]) -> (f64, f64, f64) {
    let sum = |mut bits: u64, base: usize| {
        let mut total = 0;
        while bits != 0 {
            total += weight[base + bits.trailing_zeros() as usize];
            bits &= bits - 1;
        }
        total
    };
    let (mut both, mut only_l, mut only_g) = (0usize, 0usize, 0usize);
    for (w, (a, b)) in l.words.iter().zip(&g.words).enumerate() {
        both += sum(a & b, w * 64);
        only_l += sum(a & !b, w * 64);
        only_g += sum(!a & b, w * 64);
    }
    percentages(both, only_l, only_g)
}

/// (P_LG, P_L, P_G) from the counts of pairs met by both, by L only and by G only.
fn percentages(both: usize, only_l: usize, only_g: usize) -> (f64, f64, f64) {
    let either = (both + only_l + only_g) as f64;
    if either == 0.0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    (
        100.0 * both as f64 / either,
        100.0 * only_l as f64 / either,
        100.0 * only_g as f64 / either,
    )
}
