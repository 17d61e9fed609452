//! The colours the figures share: the two agents' (as in the paper) and the D_LG groups'.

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
