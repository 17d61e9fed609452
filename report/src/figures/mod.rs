//! The report's figures as inline SVG, a file per kind: learning-curve panels, exploration
//! grids, D_LG by verdict and regret ratios (bars), D_LG against the final reward gap
//! (scatter), and the σ phase diagram, with the colours they share (`colors`).

mod bars;
mod colors;
mod curves;
mod exploration;
mod phase;
mod scatter;

pub use bars::{BarGroup, RatioBar, d_lg_bars, regret_bars};
pub use colors::{G_COLOR, GROUP_G_COLOR, GROUP_OTHER_COLOR, L_COLOR, Role};
pub use curves::{Series, curves_panel};
pub use exploration::exploration_grid;
pub use phase::{PhaseLine, PhasePoint, phase_diagram};
pub use scatter::{Point, scatter};
