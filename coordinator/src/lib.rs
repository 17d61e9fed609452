//! The `indoor` command line as a library (the binary in `main.rs` only parses and exits), so
//! that the end-to-end tests can drive its mechanisms directly.
//!
//! Dependencies point one way, and Cargo enforces it: `main` → [`commands`] → the mechanisms
//! of this crate ([`model`], [`sweep`], [`slurm`]) → the library crates `indoor_report` →
//! `indoor_store` → the core `indoor_core`, and the transport `indoor_bus`.

pub mod commands;
pub mod model;
pub mod slurm;
pub mod sweep;
