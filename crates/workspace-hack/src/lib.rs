//! No code. This crate's dependencies ask for the union of the features that the commands of
//! the workspace (`cargo test --workspace --release`, `cargo xtask`, `cargo run --release
//! --example`, the Python wheel) resolve, so that all of them reuse one build of the dependency
//! tree; see its `Cargo.toml`.
