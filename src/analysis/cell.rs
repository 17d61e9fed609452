//! One cell: a comparison and an agent type, from its runs to its numbers.

use super::Options;
use super::exploration::exploration;
use super::models::Models;
use super::records::{Cell, RunRecord};
use super::wins::win_threshold;

use crate::fidelity::Fidelity;
use crate::plan::{Comparison, Sweep};
use crate::seed;
use crate::stats::{self, BootstrapConfig, Verdict};

/// The runs of `runs` tested on `target`.
pub(super) fn tested<'a>(runs: &[&'a RunRecord], target: &str) -> Vec<&'a RunRecord> {
    runs.iter()
        .copied()
        .filter(|r| curve_of(r, target).is_some())
        .collect()
}

pub(super) fn curve_of<'a>(r: &'a RunRecord, target: &str) -> Option<&'a (String, Vec<f32>, u32)> {
    r.curves.iter().find(|(t, _, _)| t == target)
}

#[allow(clippy::too_many_arguments)]
pub(super) fn cell(
    sweep: &Sweep,
    c: &Comparison,
    agent: &str,
    eff: Fidelity,
    l: &[&RunRecord],
    g: &[&RunRecord],
    models: &Models,
    options: Options,
) -> Cell {
    let target = c.target.name();
    // Only the runs tested on this target (under `sarsa-test-learning` a training world has
    // one run per target and seed).
    let (l, g) = (tested(l, &target), tested(g, &target));
    let (l, g) = (&l[..], &g[..]);
    let curves = |runs: &[&RunRecord]| -> Vec<Vec<f64>> {
        runs.iter()
            .filter_map(|r| curve_of(r, &target))
            .map(|(_, s, _)| s.iter().map(|&x| x as f64).collect())
            .collect()
    };
    let truncated = |runs: &[&RunRecord]| {
        runs.iter()
            .filter_map(|r| curve_of(r, &target))
            .map(|x| x.2 as u64)
            .sum::<u64>()
    };
    let (lc, gc) = (curves(l), curves(g));
    let summary = |cs: &[Vec<f64>]| stats::curve_mean_sem(cs).unwrap_or_default();
    let last = |cs: &[Vec<f64>]| {
        cs.iter()
            .filter_map(|x| x.last().copied())
            .collect::<Vec<f64>>()
    };
    let (l_final, g_final) = (last(&lc), last(&gc));
    // Pairs: the same seed on both sides (they share the target's δ draw).
    let mut paired_l = Vec::new();
    let mut paired_g = Vec::new();
    let mut pairs = Vec::new();
    for lr in l {
        if let Some(gr) = g.iter().find(|gr| gr.seed == lr.seed)
            && let (Some(a), Some(b)) = (curve_of(lr, &target), curve_of(gr, &target))
        {
            paired_l.push(a.1.last().map_or(f64::NAN, |&x| x as f64));
            paired_g.push(b.1.last().map_or(f64::NAN, |&x| x as f64));
            pairs.push((*lr, *gr));
        }
    }
    let both = !l_final.is_empty() && !g_final.is_empty();
    let trivial = c.l_train == c.g_train;
    let exploration = if pairs.is_empty() {
        None
    } else {
        Some(exploration(c, eff, &pairs, models))
    };
    let (l_truncated, g_truncated) = (truncated(l), truncated(g));
    // The mean-difference CI keeps the seed it always had; the new intervals draw streams of
    // their own from it, so that no two intervals of a cell share their resamples.
    let bootstrap_seed = options.bootstrap_seed ^ sweep.sweep_seed;
    let config = |stream: u64| BootstrapConfig {
        resamples: options.bootstrap_resamples,
        ..BootstrapConfig::new(if stream == 0 {
            bootstrap_seed
        } else {
            seed::derive(&[bootstrap_seed, stream])
        })
    };
    let iqm = |finals: &[f64], stream| {
        (!finals.is_empty())
            .then(|| stats::interquartile_mean_ci(finals, config(stream)).ok())
            .flatten()
    };
    let game = models.get(&c.target, eff).game_kind();
    let threshold = win_threshold(game);
    let win_share = |finals: &[f64]| stats::share_above(finals, threshold).unwrap_or(f64::NAN);
    Cell {
        comparison: c.name.clone(),
        kind: c.kind,
        game,
        layout: c.target.layout_name().to_string(),
        target,
        l_train: c.l_train.name(),
        g_train: c.g_train.name(),
        agent: agent.to_string(),
        trivial,
        n_l: lc.len(),
        n_g: gc.len(),
        n_paired: pairs.len(),
        l_curve: summary(&lc),
        g_curve: summary(&gc),
        student: both
            .then(|| stats::student_t_test(&g_final, &l_final).ok())
            .flatten(),
        welch: both
            .then(|| stats::welch_t_test(&g_final, &l_final).ok())
            .flatten(),
        paired: (!paired_l.is_empty())
            .then(|| stats::paired_t_test(&paired_g, &paired_l).ok())
            .flatten(),
        hedges_g: if both {
            stats::hedges_g(&g_final, &l_final).unwrap_or(f64::NAN)
        } else {
            f64::NAN
        },
        bootstrap: both
            .then(|| stats::bootstrap_mean_diff_ci(&g_final, &l_final, config(0)).ok())
            .flatten(),
        p_holm: f64::NAN,
        verdict: if trivial {
            Verdict::NoDifference
        } else {
            Verdict::Undetermined
        },
        mann_whitney: both
            .then(|| stats::mann_whitney_u(&g_final, &l_final).ok())
            .flatten(),
        p_holm_mann_whitney: f64::NAN,
        rank_verdict: if trivial {
            Verdict::NoDifference
        } else {
            Verdict::Undetermined
        },
        verdicts_differ: false,
        improvement: both
            .then(|| stats::probability_of_improvement_ci(&g_final, &l_final, config(1)).ok())
            .flatten(),
        l_iqm: iqm(&l_final, 2),
        g_iqm: iqm(&g_final, 3),
        win_threshold: threshold,
        l_win_share: win_share(&l_final),
        g_win_share: win_share(&g_final),
        l_truncated,
        g_truncated,
        l_final,
        g_final,
        exploration,
        regret: None,
    }
}
