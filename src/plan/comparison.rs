//! Comparisons: one L-versus-G question, named.

use serde::{Deserialize, Serialize};

use crate::world::WorldSpec;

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

pub(super) fn comparison(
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
