//! The report's figures as inline SVG, a file per kind: learning-curve panels, exploration
//! grids, D_LG by verdict and regret ratios (bars), D_LG against the final reward gap
//! (scatter), and the σ phase diagram; here, the colours they share.

mod bars;
mod curves;
mod exploration;
mod phase;
mod scatter;

pub use bars::{BarGroup, RatioBar, d_lg_bars, regret_bars};
pub use curves::{Series, curves_panel};
pub use exploration::exploration_grid;
pub use phase::{PhaseLine, PhasePoint, phase_diagram};
pub use scatter::{Point, scatter};

/// The colours of the two agents, as in the paper: L green, G red.
pub const L_COLOR: &str = "#1a9641";
pub const G_COLOR: &str = "#d7191c";
/// Exploration grid: pairs met by both agents.
pub const BOTH_COLOR: &str = "#a0a0a0";
/// D_LG bars (the paper's colours): cells with G > L grey, the others brown.
pub const GROUP_G_COLOR: &str = "#8c8c8c";
pub const GROUP_OTHER_COLOR: &str = "#a6611a";

/// Which agent a curve belongs to.
#[derive(Clone, Copy, PartialEq)]
pub enum Role {
    L,
    G,
}

impl Role {
    pub fn color(self) -> &'static str {
        match self {
            Role::L => L_COLOR,
            Role::G => G_COLOR,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Role::L => "L",
            Role::G => "G",
        }
    }
}
