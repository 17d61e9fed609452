//! What one stored run contributes, and what the analysis finds per cell (its exploration
//! overlap and grid included; `exploration` computes them).

use serde::Serialize;

use crate::agents::BitSet;
use crate::fidelity::Fidelity;
use crate::layout::GameKind;
use crate::plan::ComparisonKind;
use crate::run::{RunResult, RunSpec};
use crate::stats::{BootstrapCi, MannWhitney, MeanSem, Spearman, TTest, Verdict};

/// What one stored run contributes.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The training world's name (`WorldSpec::name`).
    pub train: String,
    pub agent: String,
    /// The variants that acted on the run (its effective set).
    pub fidelity: Fidelity,
    /// The hyper-parameter set the run is stored under (`RunSpec::hyper`).
    pub hyper: Option<String>,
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
            hyper: spec.hyper.clone(),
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
    /// The paper's verdict: Student's test, Holm-adjusted, at α = 0.05.
    pub verdict: Verdict,
    /// Mann–Whitney U test of the final scores, G as the first sample (U is G's).
    pub mann_whitney: Option<MannWhitney>,
    /// The Mann–Whitney p-value, Holm-adjusted across the same cells as `p_holm`.
    pub p_holm_mann_whitney: f64,
    /// The non-parametric verdict: the Holm-adjusted Mann–Whitney p at α = 0.05, its
    /// direction the side of ½ that `P(G > L)` is on.
    pub rank_verdict: Verdict,
    /// The non-parametric verdict is not the paper's.
    pub verdicts_differ: bool,
    /// P(G > L) of the final scores (a tie counts ½) with its percentile bootstrap CI.
    pub improvement: Option<BootstrapCi>,
    /// Interquartile mean of each side's final scores with its percentile bootstrap CI.
    pub l_iqm: Option<BootstrapCi>,
    pub g_iqm: Option<BootstrapCi>,
    /// The final-block score above which a seed won its final block (`win_threshold`).
    pub win_threshold: f64,
    /// Share of each side's seeds that won the final block (NaN for a side with no runs).
    pub l_win_share: f64,
    pub g_win_share: f64,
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
pub(super) fn as_f32s<S: serde::Serializer>(xs: &[f64], ser: S) -> Result<S::Ok, S::Error> {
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
