//! The core of the Indoor-Training Effect engine: games turned into explicit MDPs, noise
//! injection, dynamic programming, tabular agents, the experiment protocol, the messages
//! between coordinator and workers, and statistics. No I/O: the binaries do that.

pub mod agents;
pub mod analysis;
pub mod dp;
pub mod explore;
pub mod fidelity;
pub mod games;
pub mod jump;
pub mod layout;
pub mod mdp;
pub mod noise;
pub mod plan;
pub mod protocol;
pub mod run;
pub mod seed;
pub mod stats;
