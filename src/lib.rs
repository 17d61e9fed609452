//! Core library.

pub mod stats;
