//! The integration tests of `prescribed-dynamics`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-dynamics --test it NAME::` runs one
//! file's tests.

mod common;

mod attitude;
mod errors;
mod manipulator;
mod parameters;
mod pendulum;
mod planar_arm;
mod reference;
mod sum_of_sines;
mod systems;
