//! The integration tests of `prescribed-embedded`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-embedded --test it NAME::` runs one
//! file's tests.
//! (The binary needs the `host` feature: `[[test]]` in Cargo.toml.)

mod common;

mod host;
mod reference;
