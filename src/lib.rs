//! The core of the Indoor-Training Effect engine: games turned into explicit MDPs, noise
//! injection, dynamic programming, tabular agents, the experiment protocol, sweep planning,
//! statistics and the analysis. No I/O and no transport: the binaries and `indoor-bus` do that.

pub mod agents;
pub mod analysis;
pub mod claims;
pub mod dp;
pub mod echo;
pub mod exit;
pub mod explore;
pub mod fidelity;
pub mod games;
pub mod jump;
pub mod layout;
pub mod math32;
pub mod mdp;
pub mod noise;
pub mod plan;
pub mod run;
pub mod seed;
pub mod sigma;
pub mod stats;
pub mod world;
