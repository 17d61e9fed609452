//! Sweeps: a sweep file (TOML) → comparisons → runs → jobs.
//!
//! A *comparison* is (target, L training world, G training world) × every agent type. A
//! *run* is one training (world, agent type, seed) tested on every target that needs it: G
//! trained once on the noise-free MDP serves all its targets. A *job* is a batch of runs
//! of one layout and one block of seeds, so that a worker builds each δ-environment once
//! and L and G of a seed share it. Everything here is pure: the binary reads files and
//! hands this module their text.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::AgentSpec;
use crate::claims::{Claim, ClaimFile};
use crate::explore::{Boltzmann, EpsilonGreedy, Exploration};
use crate::fidelity::{Fidelity, Variant};
use crate::layout::Layout;
use crate::run::{Protocol, RunResult, RunSpec};
use crate::sigma::{Sigma, dynamics_and_sigma};
use crate::world::WorldSpec;

/// The sweep file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Where the results live (an SQLite file path).
    pub store: String,
    #[serde(default = "default_sweep_seed")]
    pub sweep_seed: u64,
    /// Seeds per (comparison, agent type): 0 .. seeds.
    pub seeds: u64,
    /// Seeds per job.
    #[serde(default = "default_seeds_per_job")]
    pub seeds_per_job: u64,
    pub agents: Vec<String>,
    #[serde(default)]
    pub protocol: ProtocolFile,
    #[serde(default)]
    pub hyper: HyperFile,
    /// The DQN agent's hyper-parameters (SPEC 7 defaults), for `dqn-egreedy`.
    #[serde(default)]
    pub dqn: crate::agents::DqnParams,
    /// SPEC 5.2 noise comparisons: target = dynamics at σ, L on it, G on σ = 0.
    #[serde(default)]
    pub noise: Vec<NoiseGroup>,
    /// SPEC 5.2 semantic comparisons: target = one dynamics, G on another.
    #[serde(default)]
    pub semantic: Vec<SemanticGroup>,
    /// Single comparisons written out.
    #[serde(default)]
    pub comparison: Vec<ComparisonFile>,
    /// The variant sets (SPEC 8) every comparison is run under, e.g. `["exact", "authors"]`.
    #[serde(default = "default_fidelity")]
    pub fidelity: Vec<String>,
    /// The paper's claims, checked against the results in the report.
    #[serde(default)]
    pub claim: Vec<ClaimFile>,
    /// What the store keeps of the training returns (docs/store.md).
    #[serde(default)]
    pub train_returns: TrainReturns,
}

/// What a store keeps of each run's training returns: the mean of every block (the
/// default: a tenth of the bytes of the paper's protocol, all a training curve needs), or
/// also the return of every episode (`train_returns = "episodes"`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrainReturns {
    #[default]
    BlockMeans,
    Episodes,
}

impl TrainReturns {
    pub fn is_block_means(&self) -> bool {
        *self == TrainReturns::BlockMeans
    }
}

/// The most runs a sweep may have: 32 times the paper's protocol (156,000 runs). A run's spec
/// is held in memory while the plan is made and stored (about 1 KB each, 2 KB for a run
/// tested on many targets), so this keeps the plan within a few GB instead of the machine's
/// memory; a larger study is several sweeps (or `--shard`ed stores of one).
pub const MAX_RUNS: u64 = 5_000_000;

fn default_fidelity() -> Vec<String> {
    vec!["exact".to_string()]
}

fn default_sweep_seed() -> u64 {
    1
}
fn default_seeds_per_job() -> u64 {
    5
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolFile {
    pub blocks: usize,
    pub train_episodes_per_block: usize,
    pub test_episodes: usize,
    pub max_steps: usize,
}

impl Default for ProtocolFile {
    fn default() -> Self {
        let p = Protocol::default();
        ProtocolFile {
            blocks: p.blocks,
            train_episodes_per_block: p.train_episodes_per_block,
            test_episodes: p.test_episodes,
            max_steps: p.max_steps,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HyperFile {
    pub alpha: f64,
    pub gamma: f64,
    pub temperature: f64,
    pub epsilon_first: f64,
    pub epsilon_later: f64,
}

impl Default for HyperFile {
    fn default() -> Self {
        use crate::agents::*;
        HyperFile {
            alpha: DEFAULT_ALPHA,
            gamma: DEFAULT_GAMMA,
            temperature: DEFAULT_TEMPERATURE,
            epsilon_first: DEFAULT_EPSILON_FIRST,
            epsilon_later: DEFAULT_EPSILON_LATER,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseGroup {
    pub layouts: Vec<String>,
    /// Default: the game's default dynamics.
    #[serde(default)]
    pub dynamics: Vec<String>,
    pub sigmas: Vec<Sigma>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticGroup {
    pub layouts: Vec<String>,
    /// The target's dynamics (L trains on it).
    pub target: String,
    /// The dynamics G trains on.
    pub g_train: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonFile {
    /// `layout/dynamics/sigma`, e.g. `v2/random/0.5`.
    pub target: String,
    pub g_train: String,
    /// Default: the target itself.
    #[serde(default)]
    pub l_train: Option<String>,
}

/// What is wrong with a sweep file: the message names the key (and line, when known).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("{file}: {message}")]
    Toml { file: String, message: String },
    #[error("{file}: key `{key}`{}: {message}", where_written(*line, *from_set))]
    Value {
        file: String,
        key: String,
        /// The line of the file that sets the key, when it is written there.
        line: Option<usize>,
        /// The value came from a `--set` override.
        from_set: bool,
        message: String,
    },
    #[error("{file}: --set {assignment:?}: {message}")]
    Override {
        file: String,
        assignment: String,
        message: String,
    },
}

/// One L-versus-G question, for every agent type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// `target vs G-train`, stable and readable.
    pub name: String,
    pub kind: ComparisonKind,
    pub target: WorldSpec,
    pub l_train: WorldSpec,
    pub g_train: WorldSpec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComparisonKind {
    Noise,
    Semantic,
    Explicit,
}

/// A sweep with every name resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    pub store: String,
    pub sweep_seed: u64,
    pub seeds: u64,
    pub seeds_per_job: u64,
    pub agents: Vec<AgentSpec>,
    pub protocol: Protocol,
    pub comparisons: Vec<Comparison>,
    /// The variant sets every comparison is run under, as written (not reduced to what acts
    /// on each cell: [`Sweep::trainings`] does that per run).
    pub fidelities: Vec<Fidelity>,
    pub claims: Vec<Claim>,
    /// Absent from the JSON when the default, so that the sweep recorded in a store made
    /// before this key existed re-encodes to the same text.
    #[serde(default, skip_serializing_if = "TrainReturns::is_block_means")]
    pub train_returns: TrainReturns,
}

/// A batch of runs that one worker does in one go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Stable hash of the job's content (hex).
    pub id: String,
    pub runs: Vec<RunSpec>,
}

/// What a worker sends back for a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobOutcome {
    pub job_id: String,
    /// One result per run, in the job's order; or why the job failed.
    pub results: Result<Vec<RunResult>, String>,
    pub seconds: f64,
}

/// Parses a sweep file. `file` names it in errors; `layout` resolves a layout name or path to
/// the parsed layout (the binary reads files); `overrides` are `key=value` assignments.
pub fn parse_sweep(
    file: &str,
    text: &str,
    overrides: &[String],
    layout: &dyn Fn(&str) -> Result<Layout, String>,
) -> Result<Sweep, PlanError> {
    // Deserialise the file as written first, so that errors carry its line numbers.
    let toml_err = |e: toml::de::Error| PlanError::Toml {
        file: file.into(),
        message: e.to_string().trim_end().into(),
    };
    let mut sweep: SweepFile = toml::from_str(text).map_err(toml_err)?;
    if !overrides.is_empty() {
        let mut table: toml::Table = toml::from_str(text).map_err(toml_err)?;
        for assignment in overrides {
            apply_override(&mut table, assignment).map_err(|message| PlanError::Override {
                file: file.into(),
                assignment: assignment.clone(),
                message,
            })?;
        }
        sweep = SweepFile::deserialize(table.clone()).map_err(|e| {
            // The error is about the whole table; the override to blame is the first one
            // after which the file no longer reads (the file alone read above).
            let mut partial: toml::Table = toml::from_str(text).expect("read above");
            let culprit = overrides
                .iter()
                .find(|assignment| {
                    apply_override(&mut partial, assignment).expect("applied above");
                    SweepFile::deserialize(partial.clone()).is_err()
                })
                .map_or_else(|| overrides.join(" "), Clone::clone);
            PlanError::Override {
                file: file.into(),
                assignment: culprit,
                message: e.to_string().trim_end().into(),
            }
        })?;
    }
    resolve(file, &sweep, layout).map_err(|e| match e {
        PlanError::Value {
            file, key, message, ..
        } => {
            let overridden = overrides
                .iter()
                .any(|o| o.split_once('=').is_some_and(|(k, _)| k.trim() == key));
            let line = if overridden {
                None
            } else {
                line_of(text, &key)
            };
            PlanError::Value {
                file,
                key,
                line,
                from_set: overridden,
                message,
            }
        }
        other => other,
    })
}

fn where_written(line: Option<usize>, from_set: bool) -> String {
    match (line, from_set) {
        (_, true) => " (from --set)".into(),
        (Some(l), false) => format!(" (line {l})"),
        (None, false) => String::new(),
    }
}

/// The line (1-based) where a key is written: `seeds`, `protocol.blocks`, `noise[1]`.
fn line_of(text: &str, key: &str) -> Option<usize> {
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let is_key = |l: &str, k: &str| {
        l.strip_prefix(k)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
    };
    if let Some((group, index)) = key.strip_suffix(']').and_then(|k| k.split_once('[')) {
        let header = format!("[[{group}]]");
        let index: usize = index.parse().ok()?;
        return lines
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == header)
            .nth(index)
            .map(|(i, _)| i + 1);
    }
    let (table, name) = key
        .split_once('.')
        .map_or((None, key), |(t, n)| (Some(t), n));
    let mut current: Option<&str> = None;
    for (i, l) in lines.iter().enumerate() {
        if l.starts_with('[') {
            current = Some(l.trim_matches(|c| c == '[' || c == ']'));
        } else if current == table && is_key(l, name) {
            return Some(i + 1);
        }
    }
    None
}

/// `a.b=value`: the value is read as TOML (`50`, `0.1`, `[1, 2]`, `"x"`), else as a string.
fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (key, raw) = assignment.split_once('=').ok_or("expected key=value")?;
    if key.trim().split('.').any(str::is_empty) {
        return Err(if key.trim().is_empty() {
            "expected key=value, the key is empty".to_string()
        } else {
            format!("the key {key:?} has an empty part")
        });
    }
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("just parsed"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut node = table;
    for part in &parts[..parts.len() - 1] {
        node = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("`{part}` is not a table"))?;
    }
    node.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// The DQN hyper-parameters of `key=value` assignments (the keys of a sweep file's `[dqn]`
/// table, e.g. `learning_starts=500`), over the SPEC 7 defaults; for `indoor train --dqn`.
/// The error names the assignment and what is wrong with it.
pub fn dqn_params(assignments: &[String]) -> Result<crate::agents::DqnParams, String> {
    let mut table = toml::Table::new();
    for assignment in assignments {
        apply_override(&mut table, assignment).map_err(|e| format!("{assignment:?}: {e}"))?;
        crate::agents::DqnParams::deserialize(table.clone())
            .map_err(|e| format!("{assignment:?}: {}", e.to_string().trim_end()))?;
    }
    let params = crate::agents::DqnParams::deserialize(table).expect("checked one by one");
    match params.check() {
        Err(e) => Err(format!("{} must be {}", e.name, e.expected)),
        Ok(()) => Ok(params),
    }
}

fn resolve(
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
    let mut agents = Vec::new();
    for name in &f.agents {
        let mut a: AgentSpec = name
            .parse()
            .map_err(|e: crate::agents::UnknownAgent| bad("agents", e.to_string()))?;
        if let crate::agents::Algorithm::Dqn(_) = a.algorithm {
            if let Err(e) = f.dqn.check() {
                return Err(bad(
                    &format!("dqn.{}", e.name),
                    format!("must be {}, got {}", e.expected, e.value),
                ));
            }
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
    drop(add);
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

fn comparison(
    kind: ComparisonKind,
    target: WorldSpec,
    l_train: WorldSpec,
    g_train: WorldSpec,
) -> Comparison {
    let name = if l_train == target {
        format!("{} vs G:{}", target.name(), g_train.name())
    } else {
        format!(
            "{} vs L:{} G:{}",
            target.name(),
            l_train.name(),
            g_train.name()
        )
    };
    Comparison {
        name,
        kind,
        target,
        l_train,
        g_train,
    }
}

/// One training of a sweep: a world, an agent type and the variants that act on it, tested
/// on `targets`.
#[derive(Debug, Clone, PartialEq)]
pub struct Training {
    pub world: WorldSpec,
    pub agent: AgentSpec,
    /// The effective variant set (only the variants that act on this game and agent).
    pub fidelity: Fidelity,
    pub targets: Vec<WorldSpec>,
}

/// What identifies a training: its world, agent type (index in the sweep's list), effective
/// variant set and, under `sarsa-test-learning`, its one target.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TrainingKey {
    pub world: WorldSpec,
    pub agent: usize,
    pub fidelity: Fidelity,
    pub alone_on: Option<WorldSpec>,
}

/// The distinct trainings of comparisons added one by one, numbered in the order they are
/// first met: a hash map, so a sweep's trainings are found in time linear in its cells.
/// Shared by [`Sweep::trainings`] and the run limit, which counts them while the sweep is
/// resolved, before anything is planned.
#[derive(Debug, Default)]
pub struct TrainingIndex {
    ids: HashMap<TrainingKey, usize>,
}

impl TrainingIndex {
    /// Adds the two trainings (L, then G) of comparison `c` for agent type number `agent`
    /// (`spec`) under the variant set `requested`, calling `each(number, key)` for both,
    /// new or not.
    pub fn add(
        &mut self,
        c: &Comparison,
        (agent, spec): (usize, &AgentSpec),
        requested: Fidelity,
        mut each: impl FnMut(usize, &TrainingKey),
    ) {
        let fidelity = requested.effective(c.target.game(), spec.algorithm);
        let alone = fidelity.contains(Variant::SarsaTestLearning);
        for train in [&c.l_train, &c.g_train] {
            let key = TrainingKey {
                world: train.clone(),
                agent,
                fidelity,
                alone_on: alone.then(|| c.target.clone()),
            };
            let next = self.ids.len();
            let i = *self.ids.entry(key.clone()).or_insert(next);
            each(i, &key);
        }
    }

    /// The number of distinct trainings so far.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}

/// The jobs of a sweep, in a deterministic order.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub jobs: Vec<Job>,
}

impl Sweep {
    /// Every distinct training, with the targets it must be tested on, in a deterministic
    /// order. A training is (world, agent type, effective variant set): a variant set that
    /// does not act on a cell adds no runs (its runs are the exact ones, or another set's).
    /// Under `sarsa-test-learning` the tests change the training, so each target is a
    /// training of its own.
    pub fn trainings(&self) -> Vec<Training> {
        let mut index = TrainingIndex::default();
        let mut out: Vec<Training> = Vec::new();
        // Per training, the targets it already has.
        let mut tested: Vec<HashSet<&WorldSpec>> = Vec::new();
        for &requested in &self.fidelities {
            for agent in self.agents.iter().enumerate() {
                for c in &self.comparisons {
                    index.add(c, agent, requested, |i, key| {
                        if i == out.len() {
                            out.push(Training {
                                world: key.world.clone(),
                                agent: *agent.1,
                                fidelity: key.fidelity,
                                targets: Vec::new(),
                            });
                            tested.push(HashSet::new());
                        }
                        if tested[i].insert(&c.target) {
                            out[i].targets.push(c.target.clone());
                        }
                    });
                }
            }
        }
        out
    }

    /// The jobs: per layout and block of seeds, every training of that layout.
    pub fn plan(&self) -> Plan {
        // The trainings of each layout, layouts in the order first met.
        let mut by_layout: Vec<Vec<Training>> = Vec::new();
        let mut position: HashMap<String, usize> = HashMap::new();
        for t in self.trainings() {
            let next = by_layout.len();
            let i = *position
                .entry(t.world.layout_name().to_string())
                .or_insert(next);
            if i == next {
                by_layout.push(Vec::new());
            }
            by_layout[i].push(t);
        }
        let mut jobs = Vec::new();
        for trainings in &by_layout {
            let mut first = 0;
            while first < self.seeds {
                let last = (first + self.seeds_per_job).min(self.seeds);
                let mut runs = Vec::new();
                for t in trainings {
                    for seed in first..last {
                        runs.push(RunSpec {
                            train: t.world.clone(),
                            targets: t.targets.clone(),
                            agent: t.agent,
                            protocol: self.protocol,
                            sweep_seed: self.sweep_seed,
                            seed,
                            fidelity: t.fidelity,
                        });
                    }
                }
                jobs.push(Job {
                    id: job_id(&runs),
                    runs,
                });
                first = last;
            }
        }
        Plan { jobs }
    }

    /// A hash of everything that determines the results (not where they are stored, nor
    /// the claims, which only say how to read them), and what the store keeps of them. A
    /// sweep run under the exact model alone, keeping block means, hashes as it did before
    /// sweeps had variant sets and that choice.
    pub fn fingerprint(&self) -> String {
        let config = bincode::config::standard();
        let core = (
            "",
            self.sweep_seed,
            self.seeds,
            self.seeds_per_job,
            &self.agents,
            &self.protocol,
            &self.comparisons,
        );
        let sets: Vec<String> = self.fidelities.iter().map(Fidelity::to_string).collect();
        let bytes = match (self.fidelities == [Fidelity::EXACT], self.train_returns) {
            (true, TrainReturns::BlockMeans) => bincode::serde::encode_to_vec(core, config),
            (false, TrainReturns::BlockMeans) => {
                bincode::serde::encode_to_vec((core, sets), config)
            }
            (_, TrainReturns::Episodes) => {
                bincode::serde::encode_to_vec((core, sets, "train_returns=episodes"), config)
            }
        }
        .expect("plain data");
        blake3::hash(&bytes).to_hex()[..32].to_string()
    }

    /// The sweep as flat `key = value` pairs, to name what differs between two configs.
    pub fn flat(&self) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        let mut copy = self.clone();
        copy.store.clear();
        copy.claims.clear();
        let value = serde_json::to_value(&copy).expect("plain data");
        flatten("", &value, &mut out);
        out
    }
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(map) => {
            for (k, x) in map {
                flatten(
                    &if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    },
                    x,
                    out,
                );
            }
        }
        serde_json::Value::Array(items) => {
            for (i, x) in items.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
            if items.is_empty() {
                out.insert(prefix.to_string(), "[]".into());
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// A job's identity: blake3 of its runs' canonical encoding (first 128 bits, hex).
pub fn job_id(runs: &[RunSpec]) -> String {
    let config = bincode::config::standard();
    // Exact runs hash as they did before runs had a fidelity (the same bytes as the struct
    // without that field), so the job ids, and so the stores, of exact sweeps stay as they were.
    let bytes = if runs.iter().all(|r| r.fidelity.is_exact()) {
        let legacy: Vec<_> = runs
            .iter()
            .map(|r| {
                (
                    &r.train,
                    &r.targets,
                    &r.agent,
                    &r.protocol,
                    r.sweep_seed,
                    r.seed,
                )
            })
            .collect();
        bincode::serde::encode_to_vec(legacy, config)
    } else {
        bincode::serde::encode_to_vec(runs, config)
    }
    .expect("plain data");
    blake3::hash(&bytes).to_hex()[..32].to_string()
}

impl Plan {
    pub fn runs(&self) -> usize {
        self.jobs.iter().map(|j| j.runs.len()).sum()
    }

    /// Training and test episodes of the whole plan.
    pub fn episodes(&self) -> u64 {
        self.jobs
            .iter()
            .flat_map(|j| &j.runs)
            .map(|r| {
                let p = r.protocol;
                (p.blocks * (p.train_episodes_per_block + p.test_episodes * r.targets.len())) as u64
            })
            .sum()
    }
}

/// One part of a sweep split for several machines: shard `index` of `count`, 0-based
/// (`0/3`, `1/3`, `2/3`), the numbering of a Slurm array's `SLURM_ARRAY_TASK_ID` with
/// `--array=0-(count-1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

/// A shard spec that is not `I/N` with 0 <= I < N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {given:?}: {reason}")]
pub struct ShardError {
    pub given: String,
    pub reason: String,
}

impl std::str::FromStr for Shard {
    type Err = ShardError;

    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let err = |reason: &str| ShardError {
            given: s.to_string(),
            reason: reason.to_string(),
        };
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| err("expected I/N, e.g. 0/3 (shards are numbered from 0)"))?;
        let index: u32 = i
            .trim()
            .parse()
            .map_err(|_| err("the index I of I/N is not a whole number"))?;
        let count: u32 = n
            .trim()
            .parse()
            .map_err(|_| err("the count N of I/N is not a whole number"))?;
        if count == 0 {
            return Err(err("the count N must be at least 1"));
        }
        if index >= count {
            return Err(err(&format!(
                "the index must be below the count: shards of {count} are 0/{count} to {}/{count}",
                count - 1
            )));
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard (0 .. count) a job belongs to. A pure function of what identifies the job: its
/// layout and the block of seeds it holds (`first_seed / seeds_per_job`), never of its
/// position in the plan. Within a layout the blocks go round-robin over the shards, from an
/// offset hashed from the layout's name, so every shard gets a near-equal share of every
/// layout's (similar-cost) blocks, and layouts start on different shards.
///
/// Stable under growth: adding seeds adds blocks with higher numbers and moves no existing
/// job (a job whose seed block is completed keeps its block number, hence its shard);
/// adding a layout moves no job of another layout.
pub fn shard_of(layout: &str, first_seed: u64, seeds_per_job: u64, count: u32) -> u32 {
    assert!(
        count > 0 && seeds_per_job > 0,
        "shard_of: count and seeds_per_job >= 1"
    );
    let hash = blake3::hash(layout.as_bytes());
    let offset = u64::from_le_bytes(hash.as_bytes()[..8].try_into().expect("8 bytes"));
    let n = count as u64;
    let block = first_seed / seeds_per_job;
    ((offset % n + block % n) % n) as u32
}

impl Sweep {
    /// The shard a job of this sweep belongs to (see [`shard_of`]).
    pub fn shard_of_job(&self, job: &Job, count: u32) -> u32 {
        let first = &job.runs[0];
        shard_of(
            first.train.layout_name(),
            first.seed,
            self.seeds_per_job,
            count,
        )
    }

    /// The jobs of one shard with their ordinals in the whole plan (so that the shards'
    /// stores merged give the order of a single-machine store).
    pub fn shard_jobs<'p>(&self, plan: &'p Plan, shard: Shard) -> Vec<(u64, &'p Job)> {
        plan.jobs
            .iter()
            .enumerate()
            .filter(|(_, j)| self.shard_of_job(j, shard.count) == shard.index)
            .map(|(i, j)| (i as u64, j))
            .collect()
    }
}

#[cfg(test)]
mod shard_tests {
    use super::*;

    #[test]
    fn shard_specs_parse_and_bad_ones_name_the_value() {
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
        assert_eq!("0/1".parse::<Shard>().unwrap().to_string(), "0/1");
        for bad in ["3/3", "0/0", "1/0", "x/3", "1", "-1/3", "1/3/4", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn blocks_go_round_robin_per_layout_and_adding_seeds_moves_nothing() {
        for count in 1..6u32 {
            let mut per_shard = vec![0u32; count as usize];
            for block in 0..(4 * count as u64) {
                let s = shard_of("v2", block * 5, 5, count);
                assert!(s < count);
                per_shard[s as usize] += 1;
                // A later, larger sweep (more seeds) puts the same block on the same shard.
                assert_eq!(s, shard_of("v2", block * 5, 5, count));
            }
            assert!(per_shard.iter().all(|&n| n == 4), "{per_shard:?}");
        }
        // Consecutive blocks of a layout land on consecutive shards.
        let a = shard_of("p1", 0, 5, 3);
        assert_eq!(shard_of("p1", 5, 5, 3), (a + 1) % 3);
        assert_eq!(shard_of("p1", 15, 5, 3), a);
    }
}

#[cfg(test)]
mod limit_tests {
    use super::*;

    const SWEEP: &str = r#"
store = "x.sqlite"
seeds = 10
agents = ["qlearning-boltzmann"]
[[noise]]
layouts = ["v2"]
dynamics = ["random"]
sigmas = [0.5]
"#;

    fn parse(overrides: &[&str]) -> Result<Sweep, PlanError> {
        let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        parse_sweep("t.toml", SWEEP, &overrides, &|name| {
            crate::layout::builtin(name)
                .map(|text| Layout::parse(name, text).expect("built-in"))
                .ok_or_else(|| format!("no layout {name}"))
        })
    }

    #[test]
    fn too_many_runs_are_refused_before_planning_naming_the_key_and_figures() {
        // 2 trainings (L on σ = 0.5, G on σ = 0): at most 2,500,000 seeds.
        assert!(parse(&["seeds=2500000"]).is_ok());
        let e = parse(&["seeds=2500001"]).unwrap_err().to_string();
        assert_eq!(
            e,
            "t.toml: key `seeds` (from --set): 2,500,001 seeds × 2 trainings would be 5,000,002 runs; a sweep may have at most 5,000,000 runs, so at most 2,500,000 seeds here"
        );
        // The largest count TOML can write does not overflow the product.
        let e = parse(&[&format!("seeds={}", i64::MAX)]).unwrap_err();
        assert!(
            e.to_string().contains("18,446,744,073,709,551,614 runs"),
            "{e}"
        );
    }

    #[test]
    fn a_sweep_over_the_limit_is_refused_before_the_rest_is_expanded() {
        // 10,000 noise levels: 10,001 trainings (L on each, one G on σ = 0). At 1,000 seeds the
        // limit allows 5,000; the refusal comes at the 5,001st, the other 5,000 never made.
        let sigmas: Vec<String> = (1..=10_000)
            .map(|i| format!("{}", i as f64 / 1e4))
            .collect();
        let text = SWEEP.replace(
            "sigmas = [0.5]",
            &format!("sigmas = [{}]", sigmas.join(", ")),
        );
        let parse = |seeds: &str| {
            parse_sweep("t.toml", &text, &[seeds.to_string()], &|name| {
                Ok(Layout::parse(name, crate::layout::builtin(name).unwrap()).unwrap())
            })
        };
        let e = parse("seeds=1000").unwrap_err().to_string();
        assert_eq!(
            e,
            "t.toml: key `seeds` (from --set): 1,000 seeds × at least 5,001 trainings would be at least 5,001,000 runs; a sweep may have at most 5,000,000 runs, so at most 999 seeds here"
        );
        // Within the limit, every comparison is there and each training found once.
        let sweep = parse("seeds=10").unwrap();
        assert_eq!(sweep.comparisons.len(), 10_000);
        let trainings = sweep.trainings();
        assert_eq!(trainings.len(), 10_001);
        // G, trained on σ = 0, is tested on every target; each L on its own.
        assert_eq!(trainings[1].targets.len(), 10_000);
        assert!(trainings.iter().filter(|t| t.targets.len() == 1).count() == 10_000);
    }

    #[test]
    fn an_override_error_quotes_only_the_override_to_blame() {
        let e = parse(&["seeds=3", "=5"]).unwrap_err().to_string();
        assert_eq!(
            e,
            "t.toml: --set \"=5\": expected key=value, the key is empty"
        );
        let e = parse(&["seeds=3", "protocol.blocks=many", "sweep_seed=2"])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.toml: --set \"protocol.blocks=many\": "),
            "{e}"
        );
        let e = parse(&["protocol..blocks=3"]).unwrap_err().to_string();
        assert!(e.contains("has an empty part"), "{e}");
    }

    #[test]
    fn thousands_groups_digits() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(156_000), "156,000");
        assert_eq!(thousands(5_000_000), "5,000,000");
    }

    #[test]
    fn dqn_params_read_assignments_and_name_the_bad_one() {
        let set = |xs: &[&str]| dqn_params(&xs.iter().map(|x| x.to_string()).collect::<Vec<_>>());
        assert_eq!(set(&[]), Ok(crate::agents::DQN_DEFAULTS));
        let p = set(&[
            "learning_starts=500",
            "epsilon_decay_steps=2000",
            "learning_rate=1e-3",
        ])
        .unwrap();
        assert_eq!(
            (
                p.learning_starts,
                p.epsilon_decay_steps,
                p.learning_rate,
                p.batch_size
            ),
            (500, 2000, 1e-3, 32)
        );
        let e = set(&["learning_starts=500", "learning_start=5"]).unwrap_err();
        assert!(
            e.starts_with("\"learning_start=5\": unknown field `learning_start`"),
            "{e}"
        );
        let e = set(&["batch_size=many"]).unwrap_err();
        assert!(e.starts_with("\"batch_size=many\": "), "{e}");
        assert_eq!(set(&["gamma=1.5"]).unwrap_err(), "gamma must be in [0, 1]");
        assert_eq!(
            set(&["gamma"]).unwrap_err(),
            "\"gamma\": expected key=value"
        );
    }
}
