//! The integration tests of `prescribed-control`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-control --test it NAME::` runs one
//! file's tests.

mod basis_preflight;
mod controller;
mod crossing_preflight;
mod guard;
mod identification;
mod iteration;
mod nmpc_cbf;
mod optimal;
mod ppc;
mod preflight;
mod redesign;
mod settings;
mod sum_of_sines;
mod transform;
