//! From the sweep file as written to a sweep with every name resolved: agents, worlds,
//! comparisons, variant sets and claims, with the run limit checked as comparisons come.

use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;

use super::comparison::comparison;
use super::{
    Claim, Comparison, ComparisonKind, MAX_RUNS, PlanError, Sweep, SweepFile, TrainingIndex,
};
use crate::agents::AgentSpec;
use crate::explore::{Boltzmann, EpsilonGreedy, Exploration};
use crate::fidelity::Fidelity;
use crate::layout::Layout;
use crate::run::Protocol;
use crate::sigma::{Sigma, dynamics_and_sigma};
use crate::world::WorldSpec;

pub(super) fn resolve(
    file: &str,
    f: &SweepFile,
    layout: &dyn Fn(&str) -> Result<Layout, String>,
) -> Result<Sweep, PlanError> {
    let bad = |key: &str, message: String| PlanError::Value {
        file: file.into(),
        key: key.into(),
        line: None,
        from_set: false,
        message,
    };
    if f.seeds == 0 {
        return Err(bad("seeds", "must be at least 1".into()));
    }
    if f.seeds_per_job == 0 {
        return Err(bad("seeds_per_job", "must be at least 1".into()));
    }
    if f.store.trim().is_empty() {
        return Err(bad("store", "must name a file".into()));
    }
    let p = &f.protocol;
    for (v, k) in [
        (p.blocks, "protocol.blocks"),
        (
            p.train_episodes_per_block,
            "protocol.train_episodes_per_block",
        ),
        (p.test_episodes, "protocol.test_episodes"),
        (p.max_steps, "protocol.max_steps"),
    ] {
        if v == 0 {
            return Err(bad(k, "must be at least 1".into()));
        }
    }
    let h = &f.hyper;
    for (v, k, lo, hi) in [
        (h.alpha, "hyper.alpha", 0.0, 1.0),
        (h.gamma, "hyper.gamma", 0.0, 1.0),
        (h.epsilon_first, "hyper.epsilon_first", 0.0, 1.0),
        (h.epsilon_later, "hyper.epsilon_later", 0.0, 1.0),
    ] {
        if !(lo..=hi).contains(&v) {
            return Err(bad(k, format!("must be in [{lo}, {hi}], got {v}")));
        }
    }
    // Written so that a NaN alpha is refused too.
    if h.alpha.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(bad("hyper.alpha", "must be > 0".into()));
    }
    if !(h.temperature > 0.0 && h.temperature.is_finite()) {
        return Err(bad(
            "hyper.temperature",
            format!("must be a positive number, got {}", h.temperature),
        ));
    }
    if f.agents.is_empty() {
        return Err(bad("agents", "name at least one agent type".into()));
    }
    // Checked whether or not a DQN agent is listed: a `[dqn]` value no DQN could use is a
    // mistake in the file either way, and adding the agent later must not reveal it.
    if let Err(e) = f.dqn.check() {
        return Err(bad(
            &format!("dqn.{}", e.name),
            format!("must be {}, got {}", e.expected, e.value),
        ));
    }
    let mut agents = Vec::new();
    for name in &f.agents {
        let mut a: AgentSpec = name
            .parse()
            .map_err(|e: crate::agents::UnknownAgent| bad("agents", e.to_string()))?;
        if let crate::agents::Algorithm::Dqn(_) = a.algorithm {
            // The DQN agent's own values count; alpha, gamma and ε only mirror them.
            a = AgentSpec::dqn(f.dqn);
            if agents.contains(&a) {
                return Err(bad("agents", format!("{name} is listed twice")));
            }
            agents.push(a);
            continue;
        }
        a.alpha = h.alpha;
        a.gamma = h.gamma;
        a.exploration = match a.exploration {
            Exploration::Boltzmann(_) => Exploration::Boltzmann(Boltzmann {
                temperature: h.temperature,
            }),
            Exploration::EpsilonGreedy(_) => Exploration::EpsilonGreedy(EpsilonGreedy {
                first_episode: h.epsilon_first,
                later: h.epsilon_later,
            }),
        };
        if agents.contains(&a) {
            return Err(bad("agents", format!("{name} is listed twice")));
        }
        agents.push(a);
    }
    // Each layout is read and parsed once; every world on it shares the parse.
    let mut layouts: BTreeMap<String, Arc<Layout>> = BTreeMap::new();
    let mut world = |key: &str,
                     name: &str,
                     dynamics: Option<&str>,
                     sigma: Sigma|
     -> Result<WorldSpec, PlanError> {
        if !layouts.contains_key(name) {
            let parsed = layout(name).map_err(|m| bad(key, m))?;
            layouts.insert(name.to_string(), Arc::new(parsed));
        }
        // Checks the dynamics fits the game now, not in a worker.
        WorldSpec::build(&layouts[name], dynamics, sigma).map_err(|e| bad(key, e.to_string()))
    };
    if f.fidelity.is_empty() {
        return Err(bad(
            "fidelity",
            "name at least one variant set (e.g. \"exact\")".into(),
        ));
    }
    let mut fidelities = Vec::new();
    for text in &f.fidelity {
        let set: Fidelity = text
            .parse()
            .map_err(|e: crate::fidelity::FidelityError| bad("fidelity", e.to_string()))?;
        if fidelities.contains(&set) {
            return Err(bad(
                "fidelity",
                format!("{text:?} is listed twice (as {set})"),
            ));
        }
        fidelities.push(set);
    }
    // Comparisons are added one by one, duplicates dropped, and their trainings counted as
    // they come: a sweep over the run limit is refused as soon as it is, before the rest is
    // expanded (a list of millions of sigmas is not), and long before `plan()` would
    // materialise its runs.
    let entries: u128 = f
        .noise
        .iter()
        .map(|g| (g.layouts.len() * g.dynamics.len().max(1)) as u128 * g.sigmas.len() as u128)
        .chain(f.semantic.iter().map(|g| g.layouts.len() as u128))
        .sum::<u128>()
        + f.comparison.len() as u128;
    let mut comparisons: Vec<Comparison> = Vec::new();
    let mut seen: HashSet<String> = HashSet::new();
    let mut index = TrainingIndex::default();
    let mut added: u128 = 0;
    let mut add = |c: Comparison| -> Result<(), PlanError> {
        added += 1;
        if !seen.insert(c.name.clone()) {
            return Ok(());
        }
        for &requested in &fidelities {
            for agent in agents.iter().enumerate() {
                index.add(&c, agent, requested, |_, _| ());
            }
        }
        comparisons.push(c);
        let trainings = index.len() as u128;
        let runs = trainings * u128::from(f.seeds);
        if runs > u128::from(MAX_RUNS) {
            let most_seeds = (u128::from(MAX_RUNS) / trainings).max(1);
            let at_least = if added < entries { "at least " } else { "" };
            return Err(bad(
                "seeds",
                format!(
                    "{} seeds × {at_least}{} trainings would be {at_least}{} runs; a sweep may have at most {} runs, so at most {} seeds here",
                    thousands(u128::from(f.seeds)),
                    thousands(trainings),
                    thousands(runs),
                    thousands(u128::from(MAX_RUNS)),
                    thousands(most_seeds)
                ),
            ));
        }
        Ok(())
    };
    for (i, g) in f.noise.iter().enumerate() {
        let key = format!("noise[{i}]");
        let dynamics: Vec<Option<&str>> = if g.dynamics.is_empty() {
            vec![None]
        } else {
            g.dynamics.iter().map(|d| Some(d.as_str())).collect()
        };
        for layout in &g.layouts {
            for d in &dynamics {
                for &sigma in &g.sigmas {
                    let target = world(&key, layout, *d, sigma)?;
                    let g_train = target.at_sigma(Sigma::ZERO);
                    add(comparison(
                        ComparisonKind::Noise,
                        target.clone(),
                        target,
                        g_train,
                    ))?;
                }
            }
        }
    }
    for (i, g) in f.semantic.iter().enumerate() {
        let key = format!("semantic[{i}]");
        for layout in &g.layouts {
            let target = world(&key, layout, Some(&g.target), Sigma::ZERO)?;
            let g_train = world(&key, layout, Some(&g.g_train), Sigma::ZERO)?;
            add(comparison(
                ComparisonKind::Semantic,
                target.clone(),
                target,
                g_train,
            ))?;
        }
    }
    for (i, c) in f.comparison.iter().enumerate() {
        let key = format!("comparison[{i}]");
        // `layout[/dynamics[/sigma]]`.
        let mut parse = |s: &str| -> Result<WorldSpec, PlanError> {
            let (layout, tail) = match s.split_once('/') {
                None => (s, None),
                Some((l, tail)) => (l, Some(tail)),
            };
            let (dynamics, sigma) = match tail {
                None => (None, Sigma::ZERO),
                Some(tail) if tail.matches('/').count() > 1 => {
                    return Err(bad(&key, format!("{s:?}: expected layout/dynamics/sigma")));
                }
                Some(tail) => {
                    let (d, sigma) =
                        dynamics_and_sigma(tail).map_err(|e| bad(&key, format!("{s:?}: {e}")))?;
                    (Some(d), sigma)
                }
            };
            world(&key, layout, dynamics, sigma)
        };
        let target = parse(&c.target)?;
        let g_train = parse(&c.g_train)?;
        let l_train = match &c.l_train {
            Some(l) => parse(l)?,
            None => target.clone(),
        };
        for (w, what) in [(&g_train, "g_train"), (&l_train, "l_train")] {
            if w.layout_text() != target.layout_text() {
                return Err(bad(
                    &key,
                    format!(
                        "{what} is on layout {} but the target on {}",
                        w.layout_name(),
                        target.layout_name()
                    ),
                ));
            }
        }
        add(comparison(
            ComparisonKind::Explicit,
            target,
            l_train,
            g_train,
        ))?;
    }
    if comparisons.is_empty() {
        return Err(bad(
            "noise/semantic/comparison",
            "the sweep has no comparisons".into(),
        ));
    }
    let mut claims = Vec::new();
    for (i, c) in f.claim.iter().enumerate() {
        let claim = c
            .resolve(&agents)
            .map_err(|message| bad(&format!("claim[{i}]"), message))?;
        if claims.iter().any(|x: &Claim| x.id == claim.id) {
            return Err(bad(
                &format!("claim[{i}]"),
                format!("id {:?} is used twice", claim.id),
            ));
        }
        claims.push(claim);
    }
    let sweep = Sweep {
        store: f.store.clone(),
        sweep_seed: f.sweep_seed,
        seeds: f.seeds,
        seeds_per_job: f.seeds_per_job,
        agents,
        protocol: Protocol {
            blocks: p.blocks,
            train_episodes_per_block: p.train_episodes_per_block,
            test_episodes: p.test_episodes,
            max_steps: p.max_steps,
        },
        comparisons,
        fidelities,
        claims,
        train_returns: f.train_returns,
        engine: p.engine,
    };
    Ok(sweep)
}

/// `5000000` as `5,000,000`.
pub fn thousands(n: u128) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}
