//! A claim's declaration in a sweep file (`[[claim]]`) and its names resolved: part of the
//! sweep. Checking claims against results is `crate::claims`.

use serde::{Deserialize, Serialize};

use super::ComparisonKind;
use crate::agents::AgentSpec;
use crate::games::Dynamics;
use crate::layout::GameKind;
use crate::sigma::Sigma;
use crate::stats;

/// A claim as written in a sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimFile {
    /// A short name, unique in the sweep (`fig3-pacman-v4`).
    pub id: String,
    /// The paper's words.
    pub text: String,
    /// Where the paper says it (`Fig. 3`, `Supp. Perturbation Bounds`).
    pub figure: String,
    /// What the claim states: `G>L`, `G>=L`, `L>G`, `dlg-higher-when-l-better`,
    /// `spearman-positive`.
    pub states: String,
    /// The significance level of a D_LG or Spearman statement (default 0.05, resp. 0.005:
    /// the levels the paper reports).
    #[serde(default)]
    pub alpha: Option<f64>,
    /// Covered cells: each list, when given, restricts them (empty = all).
    #[serde(default)]
    pub games: Vec<String>,
    /// `noise`, `semantic`, `explicit`.
    #[serde(default)]
    pub kinds: Vec<String>,
    #[serde(default)]
    pub layouts: Vec<String>,
    /// The target's dynamics (`random`, `directional:0.3`, ...).
    #[serde(default)]
    pub dynamics: Vec<String>,
    /// The target's σ.
    #[serde(default)]
    pub sigmas: Vec<Sigma>,
    /// The dynamics G trains on (for semantic comparisons).
    #[serde(default)]
    pub g_dynamics: Vec<String>,
    #[serde(default)]
    pub agents: Vec<String>,
}

/// What a claim states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Statement {
    #[serde(rename = "G>L")]
    GBetter,
    #[serde(rename = "G>=L")]
    GAtLeast,
    #[serde(rename = "L>G")]
    LBetter,
    #[serde(rename = "dlg-higher-when-l-better")]
    DlgHigherWhenLBetter,
    #[serde(rename = "spearman-positive")]
    SpearmanPositive,
}

impl Statement {
    pub const ALL: [Statement; 5] = [
        Statement::GBetter,
        Statement::GAtLeast,
        Statement::LBetter,
        Statement::DlgHigherWhenLBetter,
        Statement::SpearmanPositive,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Statement::GBetter => "G>L",
            Statement::GAtLeast => "G>=L",
            Statement::LBetter => "L>G",
            Statement::DlgHigherWhenLBetter => "dlg-higher-when-l-better",
            Statement::SpearmanPositive => "spearman-positive",
        }
    }

    /// The level a statement's own test uses unless the claim names one.
    pub(crate) fn default_alpha(self) -> f64 {
        match self {
            Statement::SpearmanPositive => 0.005,
            _ => stats::ALPHA,
        }
    }
}

/// Which cells a claim covers (every list empty: all cells).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellFilter {
    pub games: Vec<GameKind>,
    pub kinds: Vec<ComparisonKind>,
    pub layouts: Vec<String>,
    pub dynamics: Vec<Dynamics>,
    pub sigmas: Vec<Sigma>,
    pub g_dynamics: Vec<Dynamics>,
    pub agents: Vec<String>,
}

/// A claim with its names resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub id: String,
    pub text: String,
    pub figure: String,
    pub statement: Statement,
    pub alpha: f64,
    pub cells: CellFilter,
}

impl ClaimFile {
    /// Checks the claim and resolves its names; the error says what is wrong.
    pub fn resolve(&self, agents: &[AgentSpec]) -> Result<Claim, String> {
        if self.id.trim().is_empty() {
            return Err("`id` must not be empty".into());
        }
        let statement = Statement::ALL
            .into_iter()
            .find(|s| s.name() == self.states)
            .ok_or_else(|| {
                format!(
                    "`states` {:?}: expected one of {}",
                    self.states,
                    Statement::ALL.map(Statement::name).join(", ")
                )
            })?;
        let alpha = self.alpha.unwrap_or(statement.default_alpha());
        if !(alpha > 0.0 && alpha < 1.0) {
            return Err(format!("`alpha` must be in (0, 1), got {alpha}"));
        }
        let games = self
            .games
            .iter()
            .map(|g| match g.as_str() {
                "pacman" => Ok(GameKind::Pacman),
                "pong" => Ok(GameKind::Pong),
                "breakout" => Ok(GameKind::Breakout),
                other => Err(format!(
                    "`games`: {other:?} is not a game (pacman, pong, breakout)"
                )),
            })
            .collect::<Result<_, _>>()?;
        let kinds = self
            .kinds
            .iter()
            .map(|k| match k.as_str() {
                "noise" => Ok(ComparisonKind::Noise),
                "semantic" => Ok(ComparisonKind::Semantic),
                "explicit" => Ok(ComparisonKind::Explicit),
                other => Err(format!(
                    "`kinds`: {other:?} is not a comparison kind (noise, semantic, explicit)"
                )),
            })
            .collect::<Result<_, _>>()?;
        let dynamics = |what: &str, list: &[String]| -> Result<Vec<Dynamics>, String> {
            list.iter()
                .map(|d| d.parse().map_err(|e| format!("`{what}`: {e}")))
                .collect()
        };
        let known: Vec<&str> = agents.iter().map(AgentSpec::name).collect();
        if let Some(a) = self.agents.iter().find(|a| !known.contains(&a.as_str())) {
            return Err(format!(
                "`agents`: {a:?} is not an agent type of this sweep ({})",
                known.join(", ")
            ));
        }
        Ok(Claim {
            id: self.id.clone(),
            text: self.text.clone(),
            figure: self.figure.clone(),
            statement,
            alpha,
            cells: CellFilter {
                games,
                kinds,
                layouts: self.layouts.clone(),
                dynamics: dynamics("dynamics", &self.dynamics)?,
                sigmas: self.sigmas.clone(),
                g_dynamics: dynamics("g_dynamics", &self.g_dynamics)?,
                agents: self.agents.clone(),
            },
        })
    }
}
