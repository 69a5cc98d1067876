//! Test support shared by the integration tests and the benches.

pub mod carex;
