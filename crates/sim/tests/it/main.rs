//! The integration tests of `prescribed-sim`, one test binary for the crate: each file
//! `tests/it/NAME.rs` is a module listed here (one link instead of one per file; see
//! docs/ARCHITECTURE.md, *Tests*). `cargo test --release -p prescribed-sim --test it NAME::` runs one
//! file's tests.
//! (`tests/alloc.rs` stays a binary of its own: its counting global allocator would count the
//! allocations of every other test running in the same process.)

mod paper_settings;
mod support;

mod files;
mod identification;
mod input_limit;
mod integrator;
mod known_answer;
mod manipulator;
mod metrics;
mod ppc;
mod rates;
mod start_time;
mod stepping;
mod stop_at_violation;
mod study;
mod sum_of_sines;
mod without_trace;
