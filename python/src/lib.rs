//! The native part of the Python package `prescribed` (`prescribed._native`): thin wrappers
//! over the library behind `cargo xtask` (scenario runs and sweeps through the same code path as
//! the command line, so the numbers are bit-identical) and over `critic`'s CARE solver. The
//! Python-facing API, its docstrings and its types are in `prescribed/__init__.py` and
//! `prescribed/_native.pyi`.
//!
//! Everything is behind the `python` feature (maturin turns it on), so that the workspace's
//! `cargo test` and `cargo clippy` never build PyO3.

#[cfg(feature = "python")]
mod bindings;
#[cfg(feature = "python")]
mod plants;
