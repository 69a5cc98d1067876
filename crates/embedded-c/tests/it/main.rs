//! The integration tests of `prescribed-embedded-c`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-embedded-c --test it NAME::` runs one
//! file's tests.

mod abi;
mod header;
