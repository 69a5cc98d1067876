//! The integration tests of `prescribed-critic`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-critic --test it NAME::` runs one
//! file's tests.

mod support;

mod basis;
mod buffer;
mod buffer_rank;
mod care;
mod carex;
mod fast_replay;
mod iteration;
mod law;
mod projection;
