//! Library half of the `indoor` coordinator binary, so that integration tests can drive its
//! modules directly.

pub mod report;
