//! The `indoor` command line as a library (the binary in `main.rs` only parses and exits), so
//! that the end-to-end tests can drive its mechanisms directly.
//!
//! Dependencies point one way: `main` → [`commands`] → the mechanisms ([`model`], [`sweep`],
//! [`store`], [`report`], [`slurm`], [`leftovers`]) → the core library `indoor` and the transport `indoor_bus`.

pub mod commands;
pub mod leftovers;
pub mod model;
pub mod report;
pub mod slurm;
pub mod store;
pub mod sweep;
