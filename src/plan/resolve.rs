//! From the sweep file as written to a sweep with every name resolved, one step per
//! function: counts, `[hyper]`, agents, variant sets, hyper-parameter sets, comparisons
//! (worlds, with the run limit checked as they come) and claims.

use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;

use super::comparison::comparison;
use super::{
    Claim, Comparison, ComparisonKind, HyperFile, HyperKey, HyperSet, MAX_RUNS, PlanError, Sweep,
    SweepFile, TrainingIndex, resolve_hyper_sets,
};
use crate::agents::AgentSpec;
use crate::fidelity::Fidelity;
use crate::layout::Layout;
use crate::run::Protocol;
use crate::sigma::{Sigma, dynamics_and_sigma};
use crate::world::WorldSpec;

/// An error about `key` of the sweep file; `parse_sweep` adds the line.
fn bad(file: &str, key: &str, message: String) -> PlanError {
    PlanError::Value {
        file: file.into(),
        key: key.into(),
        line: None,
        from_set: false,
        message,
    }
}

pub(super) fn resolve(
    file: &str,
    f: &SweepFile,
    layout: &dyn Fn(&str) -> Result<Layout, String>,
) -> Result<Sweep, PlanError> {
    let bad = |key: &str, message: String| bad(file, key, message);
    check_counts(f).map_err(|(key, m)| bad(key, m))?;
    check_hyper(&f.hyper).map_err(|(key, m)| bad(&key, m))?;
    let agents = agents(f).map_err(|(key, m)| bad(&key, m))?;
    let fidelities = fidelities(&f.fidelity).map_err(|m| bad("fidelity", m))?;
    let hyper_sets = resolve_hyper_sets(
        &f.hyper,
        f.protocol.blocks,
        &f.hyper_set,
        f.hyper_grid.as_ref(),
    )
    .map_err(|e| bad(&e.key, e.message))?;
    let p = &f.protocol;
    let mut sweep = Sweep {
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
        comparisons: Vec::new(),
        fidelities,
        hyper_sets,
        claims: Vec::new(),
        train_returns: f.train_returns,
        engine: p.engine,
    };
    sweep.comparisons = comparisons(file, f, &sweep, layout)?;
    sweep.claims = claims(f, &sweep.agents).map_err(|(key, m)| bad(&key, m))?;
    Ok(sweep)
}

/// The counts and names that must be there: seeds, the store, the protocol's sizes.
fn check_counts(f: &SweepFile) -> Result<(), (&'static str, String)> {
    if f.seeds == 0 {
        return Err(("seeds", "must be at least 1".into()));
    }
    if f.seeds_per_job == 0 {
        return Err(("seeds_per_job", "must be at least 1".into()));
    }
    if f.store.trim().is_empty() {
        return Err(("store", "must name a file".into()));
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
            return Err((k, "must be at least 1".into()));
        }
    }
    Ok(())
}

/// `[hyper]`'s values, in the ranges a hyper-parameter set's must be in ([`HyperKey::check`]).
fn check_hyper(h: &HyperFile) -> Result<(), (String, String)> {
    for (key, v) in [
        (HyperKey::Alpha, h.alpha),
        (HyperKey::Gamma, h.gamma),
        (HyperKey::Temperature, h.temperature),
        (HyperKey::EpsilonFirst, h.epsilon_first),
        (HyperKey::EpsilonLater, h.epsilon_later),
    ] {
        key.check(v)
            .map_err(|m| (format!("hyper.{}", key.name()), m))?;
    }
    Ok(())
}

/// The agent types by name, with `[hyper]`'s values (the DQN's own from `[dqn]`).
fn agents(f: &SweepFile) -> Result<Vec<AgentSpec>, (String, String)> {
    let h = &f.hyper;
    if f.agents.is_empty() {
        return Err(("agents".into(), "name at least one agent type".into()));
    }
    // Checked whether or not a DQN agent is listed: a `[dqn]` value no DQN could use is a
    // mistake in the file either way, and adding the agent later must not reveal it.
    if let Err(e) = f.dqn.check() {
        return Err((
            format!("dqn.{}", e.name),
            format!("must be {}, got {}", e.expected, e.value),
        ));
    }
    let mut agents = Vec::new();
    for name in &f.agents {
        let mut a: AgentSpec = name
            .parse()
            .map_err(|e: crate::agents::UnknownAgent| ("agents".to_string(), e.to_string()))?;
        a = if let crate::agents::Algorithm::Dqn(_) = a.algorithm {
            // The DQN agent's own values count; alpha, gamma and ε only mirror them.
            AgentSpec::dqn(f.dqn)
        } else {
            HyperSet::defaults(h, f.protocol.blocks).agent(&a)
        };
        if agents.contains(&a) {
            return Err(("agents".into(), format!("{name} is listed twice")));
        }
        agents.push(a);
    }
    Ok(agents)
}

/// The variant sets by name, each once.
fn fidelities(names: &[String]) -> Result<Vec<Fidelity>, String> {
    if names.is_empty() {
        return Err("name at least one variant set (e.g. \"exact\")".into());
    }
    let mut fidelities = Vec::new();
    for text in names {
        let set: Fidelity = text
            .parse()
            .map_err(|e: crate::fidelity::FidelityError| e.to_string())?;
        if fidelities.contains(&set) {
            return Err(format!("{text:?} is listed twice (as {set})"));
        }
        fidelities.push(set);
    }
    Ok(fidelities)
}

/// The comparisons of the noise, semantic and explicit groups, duplicates dropped. They are
/// added one by one and their trainings (under every variant set and agent setting of
/// `sweep`) counted as they come: a sweep over the run limit is refused as soon as it is,
/// before the rest is expanded (a list of millions of sigmas is not), and long before
/// `plan()` would materialise its runs.
fn comparisons(
    file: &str,
    f: &SweepFile,
    sweep: &Sweep,
    layout: &dyn Fn(&str) -> Result<Layout, String>,
) -> Result<Vec<Comparison>, PlanError> {
    let bad = |key: &str, message: String| bad(file, key, message);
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
    let entries: u128 = f
        .noise
        .iter()
        .map(|g| (g.layouts.len() * g.dynamics.len().max(1)) as u128 * g.sigmas.len() as u128)
        .chain(f.semantic.iter().map(|g| g.layouts.len() as u128))
        .sum::<u128>()
        + f.comparison.len() as u128;
    let settings = sweep.agent_settings();
    let mut comparisons: Vec<Comparison> = Vec::new();
    let mut seen: HashSet<String> = HashSet::new();
    let mut index = TrainingIndex::default();
    let mut added: u128 = 0;
    let mut add = |c: Comparison| -> Result<(), PlanError> {
        added += 1;
        if !seen.insert(c.name.clone()) {
            return Ok(());
        }
        for &requested in &sweep.fidelities {
            for setting in &settings {
                index.add(&c, setting, requested, |_, _| ());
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
    Ok(comparisons)
}

/// The claims, each id once.
fn claims(f: &SweepFile, agents: &[AgentSpec]) -> Result<Vec<Claim>, (String, String)> {
    let mut claims = Vec::new();
    for (i, c) in f.claim.iter().enumerate() {
        let key = format!("claim[{i}]");
        let claim = c.resolve(agents).map_err(|m| (key.clone(), m))?;
        if claims.iter().any(|x: &Claim| x.id == claim.id) {
            return Err((key, format!("id {:?} is used twice", claim.id)));
        }
        claims.push(claim);
    }
    Ok(claims)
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
