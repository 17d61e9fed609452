//! Library half of the `indoor-worker` binary, so that tests and benches can drive its modules.

pub mod bus;
