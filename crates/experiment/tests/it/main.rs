//! The integration tests of `prescribed-experiment`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-experiment --test it NAME::` runs one
//! file's tests.

mod known_answer;
mod optimal;
mod unit;
