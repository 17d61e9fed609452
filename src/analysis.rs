//! From a sweep's results to the paper's numbers (SPEC 6): per comparison and agent type
//! the L and G curves, the final-point tests and verdict, exploration overlap (D_LG),
//! regret against the DP optimum; across comparisons the Holm adjustment, D_LG by verdict
//! and the Spearman correlation between D_LG and R_G - R_L per game.
//!
//! Pure: it takes the sweep and the runs' results in memory and rebuilds the MDPs it needs.

use std::collections::HashMap;

use serde::Serialize;

use crate::agents::{AgentSpec, BitSet};
use crate::dp;
use crate::fidelity::Fidelity;
use crate::games::GameError;
use crate::layout::GameKind;
use crate::mdp::Mdp;
use crate::noise::{DeltaEnv, Sign, UnitNoise};
use crate::plan::{Comparison, ComparisonKind, Sweep};
use crate::run::{RunResult, RunSpec, noise_seed, noise_sign};
use crate::stats::{self, BootstrapCi, BootstrapConfig, MeanSem, Spearman, TTest, Verdict};
use crate::world::{MdpKey, WorldSpec};

/// What one stored run contributes.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The training world's name (`WorldSpec::name`).
    pub train: String,
    pub agent: String,
    /// The variants that acted on the run (its effective set).
    pub fidelity: Fidelity,
    pub seed: u64,
    /// (target name, scores per block, truncated test episodes). The scores are f32, the
    /// precision a store keeps (docs/store.md): a sweep's runs take half the memory, and an
    /// analysis of results in memory is the one of the same results read from a store.
    pub curves: Vec<(String, Vec<f32>, u32)>,
    pub train_truncated: u32,
    pub visited_states: BitSet,
    pub taken_rows: BitSet,
}

impl RunRecord {
    /// The record of a run's result.
    pub fn from_run(spec: &RunSpec, result: &RunResult) -> RunRecord {
        RunRecord {
            train: spec.train.name(),
            agent: spec.agent.name().to_string(),
            fidelity: spec.effective_fidelity(),
            seed: spec.seed,
            curves: result
                .targets
                .iter()
                .map(|t| {
                    let scores = t.scores.iter().map(|&x| x as f32).collect();
                    (t.target.clone(), scores, t.truncated)
                })
                .collect(),
            train_truncated: result.train_truncated,
            visited_states: result.visited_states.clone(),
            taken_rows: result.taken_rows.clone(),
        }
    }
}

/// Overlap of the (state, action) pairs L and G met, as percentages of the pairs either met.
#[derive(Debug, Clone, Serialize)]
pub struct Coverage {
    pub p_lg: f64,
    pub p_l: f64,
    pub p_g: f64,
    /// D_LG = P_L + P_G, mean over paired seeds.
    pub d_lg: f64,
    pub d_lg_sem: f64,
    pub per_seed_d_lg: Vec<f64>,
}

/// The exploration grid of one seed: per target row (state, action), who met it. Serialised
/// (report.json) with the cells as one string of codes, `codes`: character `s * n_actions +
/// a` is the code of state s and action a, `0` for a pair met by neither or an action the
/// state does not have (a tenth of the size of a list of triples).
#[derive(Debug, Clone)]
pub struct Grid {
    pub seed: u64,
    pub n_states: usize,
    pub n_actions: usize,
    pub action_names: Vec<String>,
    /// (target state, action, 1 = both, 2 = only L, 3 = only G), by state coverage.
    pub cells: Vec<(u32, u8, u8)>,
}

impl Grid {
    /// The cells as [`Grid`]'s string of codes.
    pub fn codes(&self) -> String {
        let mut codes = vec![b'0'; self.n_states * self.n_actions];
        for &(s, a, code) in &self.cells {
            if let Some(c) = codes.get_mut(s as usize * self.n_actions + a as usize) {
                *c = b'0' + code;
            }
        }
        String::from_utf8(codes).expect("ASCII digits")
    }
}

impl Serialize for Grid {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = ser.serialize_struct("Grid", 5)?;
        st.serialize_field("seed", &self.seed)?;
        st.serialize_field("n_states", &self.n_states)?;
        st.serialize_field("n_actions", &self.n_actions)?;
        st.serialize_field("action_names", &self.action_names)?;
        st.serialize_field("codes", &self.codes())?;
        st.end()
    }
}

/// Values that are f32 (scores, as a store keeps them) serialised as f32: the shortest
/// decimal that reads back as the same f32 (`12.3`, not `12.300000190734863`, the f64 that
/// holds it).
fn as_f32s<S: serde::Serializer>(xs: &[f64], ser: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = ser.serialize_seq(Some(xs.len()))?;
    for &x in xs {
        seq.serialize_element(&(x as f32))?;
    }
    seq.end()
}

#[derive(Debug, Clone, Serialize)]
pub struct Exploration {
    /// The paper's count: a pair is met when its state was visited.
    pub by_state: Coverage,
    /// The stricter count: the action was actually taken in that state.
    pub by_action: Coverage,
    pub grid: Grid,
}

#[derive(Debug, Clone, Serialize)]
pub struct Regret {
    /// Optimal expected undiscounted return of the target within the step cap.
    pub r_star: f64,
    /// δ draws R* is averaged over (0 for a noise-free target).
    pub noise_draws: usize,
    /// Σ over blocks of (R* - mean score).
    pub l_regret: f64,
    pub g_regret: f64,
    /// L regret / G regret: above 1, G came closer to the optimum.
    pub ratio: f64,
}

/// One comparison for one agent type.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub comparison: String,
    pub kind: ComparisonKind,
    pub game: GameKind,
    pub layout: String,
    pub target: String,
    pub l_train: String,
    pub g_train: String,
    pub agent: String,
    /// L and G are the same training (σ = 0 target): identical by construction.
    pub trivial: bool,
    pub n_l: usize,
    pub n_g: usize,
    pub n_paired: usize,
    pub l_curve: Vec<MeanSem>,
    pub g_curve: Vec<MeanSem>,
    /// The seeds' final scores: f32 values (the last points of their curves), serialised as
    /// f32.
    #[serde(serialize_with = "as_f32s")]
    pub l_final: Vec<f64>,
    #[serde(serialize_with = "as_f32s")]
    pub g_final: Vec<f64>,
    pub student: Option<TTest>,
    pub welch: Option<TTest>,
    pub paired: Option<TTest>,
    pub hedges_g: f64,
    pub bootstrap: Option<BootstrapCi>,
    /// Student p-value, Holm-adjusted across the non-trivial cells of the sweep.
    pub p_holm: f64,
    pub verdict: Verdict,
    pub l_truncated: u64,
    pub g_truncated: u64,
    pub exploration: Option<Exploration>,
    pub regret: Option<Regret>,
}

#[derive(Debug, Clone, Serialize)]
pub struct VerdictGroups {
    /// Mean D_LG (state coverage) of the cells with G > L, and of the others.
    pub g_better_d_lg: Vec<f64>,
    pub others_d_lg: Vec<f64>,
    pub test: Option<TTest>,
}

/// The paper's Fig. 6 e/f: per game, mean D_LG of the cells where G > L against those where
/// L > G ("vice-versa"), with a two-sided Student t-test.
#[derive(Debug, Clone, Serialize)]
pub struct GameVerdictGroups {
    pub game: GameKind,
    pub g_better_d_lg: Vec<f64>,
    pub l_better_d_lg: Vec<f64>,
    pub test: Option<TTest>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GameCorrelation {
    pub game: GameKind,
    /// Spearman ρ between D_LG and R_G - R_L over the game's non-trivial cells.
    pub spearman: Option<Spearman>,
    pub n: usize,
}

/// The analysis of one variant set of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    /// The variant set (canonical name, as the sweep file names it: `exact`, `authors`, ...).
    pub fidelity: String,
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

/// For each state and each row of a target MDP, the matching state / row of a training MDP.
struct Matching {
    states: Vec<Option<u32>>,
    rows: Vec<Option<u32>>,
    /// Every state and row matches itself (L trains on the target's own model; so does G
    /// when only σ differs): the training run's sets are already the target's.
    identity: bool,
}

impl Matching {
    fn new(target: &Mdp, train: &Mdp) -> Matching {
        let (states, rows) = (target.match_states(train), target.match_rows(train));
        let same = |m: &[Option<u32>], n: usize| {
            m.len() == n && m.iter().enumerate().all(|(i, &t)| t == Some(i as u32))
        };
        let identity = same(&states, train.n_states()) && same(&rows, train.n_rows());
        Matching {
            states,
            rows,
            identity,
        }
    }
}

/// MDPs by world (as a variant set builds them: `physics`, `teleport-noop`), and identity
/// matchings between them, built once.
struct Models {
    mdps: HashMap<MdpKey, Mdp>,
    /// (target, training) → the matching.
    matches: HashMap<(MdpKey, MdpKey), Matching>,
}

impl Models {
    /// Builds the MDPs of every world of the sweep under every effective set of `fidelity`
    /// (one per agent type), and the matchings its comparisons need.
    fn new(sweep: &Sweep, fidelity: Fidelity) -> Result<Models, GameError> {
        let mut models = Models {
            mdps: HashMap::new(),
            matches: HashMap::new(),
        };
        for c in &sweep.comparisons {
            for agent in &sweep.agents {
                let eff = effective(fidelity, c, agent);
                for w in [&c.target, &c.l_train, &c.g_train] {
                    if let std::collections::hash_map::Entry::Vacant(slot) =
                        models.mdps.entry(w.mdp_key(eff))
                    {
                        slot.insert(w.build_mdp(eff)?);
                    }
                }
                for train in [&c.l_train, &c.g_train] {
                    let pair = (c.target.mdp_key(eff), train.mdp_key(eff));
                    if !models.matches.contains_key(&pair) {
                        let (target, train) = (&models.mdps[&pair.0], &models.mdps[&pair.1]);
                        models.matches.insert(pair, Matching::new(target, train));
                    }
                }
            }
        }
        Ok(models)
    }

    fn get(&self, w: &WorldSpec, eff: Fidelity) -> &Mdp {
        &self.mdps[&w.mdp_key(eff)]
    }
}

/// The variants of `fidelity` that act on the runs of comparison `c` with `agent`.
fn effective(fidelity: Fidelity, c: &Comparison, agent: &AgentSpec) -> Fidelity {
    fidelity.effective(c.target.game(), agent.algorithm)
}

/// Analyses the sweep once per variant set it ran, in the sweep's order.
pub fn analyse_all(
    sweep: &Sweep,
    runs: &[RunRecord],
    options: Options,
) -> Result<Vec<Analysis>, GameError> {
    analyse_all_with(sweep, runs, options, &OptimalReturns::default())
}

/// [`analyse_all`] with R* values computed beforehand ([`OptimalReturns::of_sweep`]).
pub fn analyse_all_with(
    sweep: &Sweep,
    runs: &[RunRecord],
    options: Options,
    known: &OptimalReturns,
) -> Result<Vec<Analysis>, GameError> {
    sweep
        .fidelities
        .iter()
        .map(|&f| analyse_with(sweep, f, runs, options, known))
        .collect()
}

/// What R* of a cell's target depends on: the target, its model under the cell's effective
/// variant set, the sign rule of its δ draws and how many draws (the sweep's seeds and step
/// cap are the same for every cell of a sweep).
type StarKey = (String, MdpKey, bool, usize);

fn star_key(fidelity: Fidelity, c: &Comparison, agent: &AgentSpec, draws: usize) -> StarKey {
    let eff = effective(fidelity, c, agent);
    (
        c.target.name(),
        c.target.mdp_key(eff),
        noise_sign(eff) == crate::noise::Sign::Clipped,
        draws,
    )
}

/// R* (and its δ draws) of the targets of a sweep's cells, computed before the runs are read:
/// the dynamic programming needs its dense noise rows (up to 40 MB a target for the paper's
/// MDPs) only while the runs are not in memory, and variant sets that leave a target's model
/// alone share its R*. Only values; [`analyse_with`] computes any it is not given.
#[derive(Debug, Clone, Default)]
pub struct OptimalReturns {
    values: HashMap<StarKey, (f64, usize)>,
}

impl OptimalReturns {
    /// R* of the target of every cell of every variant set of `sweep`, each computed once, on
    /// every core.
    pub fn of_sweep(sweep: &Sweep, options: Options) -> Result<OptimalReturns, GameError> {
        let mut out = OptimalReturns::default();
        for &fidelity in &sweep.fidelities {
            let models = Models::new(sweep, fidelity)?;
            let mut needed: Vec<(StarKey, (&Comparison, Fidelity))> = Vec::new();
            for c in &sweep.comparisons {
                for agent in &sweep.agents {
                    let key = star_key(fidelity, c, agent, options.regret_noise_draws);
                    if !out.values.contains_key(&key) && !needed.iter().any(|(k, _)| *k == key) {
                        needed.push((key, (c, effective(fidelity, c, agent))));
                    }
                }
            }
            let targets: Vec<(&Comparison, Fidelity)> = needed.iter().map(|(_, t)| *t).collect();
            let stars = r_stars(sweep, &targets, &models, options.regret_noise_draws);
            out.values
                .extend(needed.into_iter().map(|(k, _)| k).zip(stars));
        }
        Ok(out)
    }

    /// Every value, in a stable order (target, model, sign rule, draws): what a store keeps
    /// of R* so that a report need not solve it again.
    pub fn entries(&self) -> Vec<OptimalReturn> {
        let mut keyed: Vec<_> = self.values.iter().collect();
        keyed.sort_by(|a, b| a.0.cmp(b.0));
        keyed
            .into_iter()
            .map(
                |((target, (layout_text, dynamics, physics), clipped, draws), &(r_star, n))| {
                    OptimalReturn {
                        target: target.clone(),
                        layout_text: layout_text.clone(),
                        model_dynamics: dynamics.clone(),
                        physics: *physics,
                        clipped: *clipped,
                        draws: *draws,
                        r_star,
                        noise_draws: n,
                    }
                },
            )
            .collect()
    }

    /// The values of [`OptimalReturns::entries`].
    pub fn from_entries(entries: impl IntoIterator<Item = OptimalReturn>) -> OptimalReturns {
        OptimalReturns {
            values: entries
                .into_iter()
                .map(|e| {
                    (
                        (
                            e.target,
                            (e.layout_text, e.model_dynamics, e.physics),
                            e.clipped,
                            e.draws,
                        ),
                        (e.r_star, e.noise_draws),
                    )
                })
                .collect(),
        }
    }
}

/// One R* of [`OptimalReturns`]: a cell's target under a model and sign rule, over the first
/// `draws` δ draws, and its value.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimalReturn {
    /// The target world's name, e.g. `v2/random/0.5`.
    pub target: String,
    /// The model it is solved in: layout text, dynamics built, authors' physics.
    pub layout_text: String,
    pub model_dynamics: String,
    pub physics: bool,
    /// δ clipped at 0 (`signed-noise`) instead of |δ|.
    pub clipped: bool,
    /// The draws asked for ([`Options::regret_noise_draws`]).
    pub draws: usize,
    pub r_star: f64,
    /// The draws R* is the mean over (0 for a noise-free target).
    pub noise_draws: usize,
}

/// Analyses every comparison × agent type of the sweep under the variant set `fidelity`,
/// from the runs present (a partial sweep gives cells with fewer seeds). A cell's runs are
/// those whose effective set is what `fidelity` reduces to on the cell's game and agent.
pub fn analyse(
    sweep: &Sweep,
    fidelity: Fidelity,
    runs: &[RunRecord],
    options: Options,
) -> Result<Analysis, GameError> {
    analyse_with(sweep, fidelity, runs, options, &OptimalReturns::default())
}

/// [`analyse`], taking R* from `known` where it holds it.
pub fn analyse_with(
    sweep: &Sweep,
    fidelity: Fidelity,
    runs: &[RunRecord],
    options: Options,
    known: &OptimalReturns,
) -> Result<Analysis, GameError> {
    let all = vec![(0..sweep.comparisons.len()).collect()];
    analyse_in_groups(
        sweep,
        fidelity,
        options,
        || Ok(known),
        &all,
        |_| Ok::<_, GameError>(std::borrow::Cow::Borrowed(runs)),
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

/// [`analyse_with`], reading the runs group by group: `groups` partitions the comparisons
/// (e.g. [`layout_groups`]), and `runs_of(g)` gives (at least) the runs the comparisons of
/// group `g` train on. Only one group's runs are held at a time; the analysis is the same as
/// of all runs at once. `known` gives the R* known beforehand; it is asked for once, after
/// every cell was computed, so that R* may be computed meanwhile elsewhere (the report does
/// it on another thread while it reads the store).
pub fn analyse_in_groups<'r, 'k, E: From<GameError>>(
    sweep: &Sweep,
    fidelity: Fidelity,
    options: Options,
    known: impl FnOnce() -> Result<&'k OptimalReturns, E>,
    groups: &[Vec<usize>],
    mut runs_of: impl FnMut(usize) -> Result<std::borrow::Cow<'r, [RunRecord]>, E>,
) -> Result<Analysis, E> {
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
    let mut slots: Vec<Option<Cell>> = vec![None; pairs.len()];
    for (g, members) in groups.iter().enumerate() {
        let runs = runs_of(g)?;
        let mut by_training: HashMap<(&str, &str, Fidelity), Vec<&RunRecord>> = HashMap::new();
        for r in runs.iter() {
            by_training
                .entry((r.train.as_str(), r.agent.as_str(), r.fidelity))
                .or_default()
                .push(r);
        }
        for list in by_training.values_mut() {
            list.sort_by_key(|r| r.seed);
        }
        let mine: Vec<usize> = members
            .iter()
            .flat_map(|&c| (0..n_agents).map(move |a| c * n_agents + a))
            .collect();
        let empty = Vec::new();
        let done = par_map(&mine, |&i| {
            let (c, agent) = pairs[i];
            let name = agent.name();
            let eff = effective(fidelity, c, agent);
            let (l_name, g_name) = (c.l_train.name(), c.g_train.name());
            let l = by_training
                .get(&(l_name.as_str(), name, eff))
                .unwrap_or(&empty);
            let g = by_training
                .get(&(g_name.as_str(), name, eff))
                .unwrap_or(&empty);
            cell(sweep, c, name, eff, l, g, &models, options)
        });
        for (i, cell) in mine.into_iter().zip(done) {
            slots[i] = Some(cell);
        }
    }
    let mut cells: Vec<Cell> = slots
        .into_iter()
        .map(|c| c.expect("the groups cover every comparison"))
        .collect();
    // R* of every target a cell with both curves needs and `known` does not hold.
    let known = known()?;
    let mut needed: Vec<(StarKey, (&Comparison, Fidelity))> = Vec::new();
    for (&(c, agent), cell) in pairs.iter().zip(&cells) {
        let key = star_key(fidelity, c, agent, options.regret_noise_draws);
        if !cell.l_curve.is_empty()
            && !cell.g_curve.is_empty()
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
    for (&(c, agent), cell) in pairs.iter().zip(&mut cells) {
        if cell.l_curve.is_empty() || cell.g_curve.is_empty() {
            continue;
        }
        let (r_star, draws) = r_star_of(&star_key(fidelity, c, agent, options.regret_noise_draws))
            .expect("computed above when not known");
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
    for (&i, &p) in idx.iter().zip(&adjusted) {
        let c = &mut cells[i];
        c.p_holm = p;
        c.verdict = if c.g_final.is_empty() || c.l_final.is_empty() {
            Verdict::Undetermined
        } else {
            stats::verdict(&c.g_final, &c.l_final, p, stats::ALPHA).unwrap_or(Verdict::Undetermined)
        };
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
    Ok(Analysis {
        fidelity: fidelity.to_string(),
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
    })
}

/// `f` of every item, in order, computed on as many threads as the machine has cores (each
/// thread takes the next item not yet taken, so slow items do not hold up the others).
fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else {
                            return mine;
                        };
                        mine.push((i, f(item)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// The runs of `runs` tested on `target`.
fn tested<'a>(runs: &[&'a RunRecord], target: &str) -> Vec<&'a RunRecord> {
    runs.iter()
        .copied()
        .filter(|r| curve_of(r, target).is_some())
        .collect()
}

fn curve_of<'a>(r: &'a RunRecord, target: &str) -> Option<&'a (String, Vec<f32>, u32)> {
    r.curves.iter().find(|(t, _, _)| t == target)
}

#[allow(clippy::too_many_arguments)]
fn cell(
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
    Cell {
        comparison: c.name.clone(),
        kind: c.kind,
        game: models.get(&c.target, eff).game_kind(),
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
            .then(|| {
                let mut cfg = BootstrapConfig::new(options.bootstrap_seed ^ sweep.sweep_seed);
                cfg.resamples = options.bootstrap_resamples;
                stats::bootstrap_mean_diff_ci(&g_final, &l_final, cfg).ok()
            })
            .flatten(),
        p_holm: f64::NAN,
        verdict: if trivial {
            Verdict::NoDifference
        } else {
            Verdict::Undetermined
        },
        l_truncated,
        g_truncated,
        l_final,
        g_final,
        exploration,
        regret: None,
    }
}

/// L's and G's visited sets mapped into the target MDP's rows, per paired seed.
fn exploration(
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

/// R* of the targets of cells (with their effective sets), each the mean over the δ draws
/// of its first seeds for a noisy one: every (target, draw) is one dynamic programme, all of
/// them spread over every core (a sweep's targets have 1 or `draws` of them, so per target
/// the last ones would leave cores idle).
///
/// R* of a target under its effective set: dynamic programming on its explicit model
/// (as `physics` and `teleport-noop` build it; δ with the sign rule of `signed-noise`). Under
/// `jump`, `noise-per-episode` and `aliased-ball` the agents play something the explicit
/// model does not hold (docs/fidelity.md); R* is then that of the model.
fn r_stars(
    sweep: &Sweep,
    targets: &[(&Comparison, Fidelity)],
    models: &Models,
    draws: usize,
) -> Vec<(f64, usize)> {
    let horizon = sweep.protocol.max_steps;
    let draws = draws.clamp(1, sweep.seeds.max(1) as usize);
    // One programme per model and draw: the targets of one MDP and sign rule at several σ
    // share the draw's unit noise, and are solved together (one pass over it a sweep).
    type Programme = (MdpKey, Sign, Option<u64>);
    let mut programmes: Vec<(Programme, Vec<usize>)> = Vec::new();
    for (t, (c, eff)) in targets.iter().enumerate() {
        let key = c.target.mdp_key(*eff);
        let own: Vec<Option<u64>> = if c.target.sigma().is_zero() {
            vec![None]
        } else {
            (0..draws as u64).map(Some).collect()
        };
        for draw in own {
            // A noise-free target is a programme of its own.
            let programme = (key.clone(), noise_sign(*eff), draw);
            match programmes
                .iter_mut()
                .find(|(p, _)| draw.is_some() && *p == programme)
            {
                Some((_, members)) => members.push(t),
                None => programmes.push((programme, vec![t])),
            }
        }
    }
    // The costliest first (a dense sweep is rows × states products per world; the noise-free
    // ones are cheap), so that the last to finish are short and no core waits on a long one.
    let cost = |i: usize| {
        let ((_, _, draw), members) = &programmes[i];
        let (c, eff) = targets[members[0]];
        let mdp = models.get(&c.target, eff);
        mdp.n_rows() * draw.map_or(1, |_| mdp.n_states() * members.len())
    };
    let mut order: Vec<usize> = (0..programmes.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(cost(i)));
    let solved = par_map(&order, |&i| {
        let ((_, sign, draw), members) = &programmes[i];
        let (c, eff) = targets[members[0]];
        let mdp = models.get(&c.target, eff);
        let Some(k) = *draw else {
            return vec![dp::undiscounted(mdp, None, horizon).v[0]];
        };
        let unit = std::sync::Arc::new(UnitNoise::with_sign(
            mdp,
            noise_seed(sweep.sweep_seed, k),
            *sign,
        ));
        let envs: Vec<DeltaEnv> = members
            .iter()
            .map(|&t| DeltaEnv::scaled(unit.clone(), targets[t].0.target.sigma()))
            .collect();
        let envs: Vec<&DeltaEnv> = envs.iter().collect();
        dp::undiscounted_together(mdp, &envs, horizon)
            .iter()
            .map(|s| s.v[0])
            .collect()
    });
    // Each target's R*: its draws' values summed in draw order (as one target's draws
    // always were), over their number.
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); programmes.len()];
    for (&i, v) in order.iter().zip(solved) {
        values[i] = v;
    }
    let mut by_draw: Vec<Vec<(Option<u64>, f64)>> = vec![Vec::new(); targets.len()];
    for (((_, _, draw), members), values) in programmes.iter().zip(values) {
        for (&t, v) in members.iter().zip(values) {
            by_draw[t].push((*draw, v));
        }
    }
    by_draw
        .into_iter()
        .map(|mut values| {
            values.sort_by_key(|(draw, _)| *draw);
            let total = values.iter().fold(0.0, |sum, (_, v)| sum + v);
            match values[0].0 {
                None => (total, 0),
                Some(_) => (total / values.len() as f64, values.len()),
            }
        })
        .collect()
}
