//! The integration tests of `xtask`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p xtask --test it NAME::` runs one
//! file's tests.

mod cli;
mod output_safety;
mod unit;
