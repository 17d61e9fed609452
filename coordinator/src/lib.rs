//! Library half of the `indoor` coordinator binary, so that integration tests can drive its
//! modules directly.

pub mod bus;
pub mod report;
