//! xtask's unit tests, one module per module of `src` (`unit::figures_sweep` tests
//! `xtask::figures::sweep`). They live in the `it` binary rather than in `src` under `cfg(test)`,
//! so `cargo test` compiles the library once (`[lib] test = false`; issue 25); what they reach of
//! the crate's internals is `#[doc(hidden)] pub`.

mod command_reproduce;
mod figures_sweep;
mod plot;
mod report;

/// The library has no `cfg(test)` build (`[lib] test = false`), so a test written in `src`
/// would never run: there must be none (the binary's `main.rs` has none either).
#[test]
fn no_test_is_left_in_src() {
    fn walk(dir: &std::path::Path, found: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).expect("src is readable") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                walk(&path, found);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).expect("a source file");
                for (i, line) in text.lines().enumerate() {
                    let l = line.trim_start();
                    if l.starts_with("#[test]") || l.starts_with("#[cfg(test)]") {
                        found.push(format!("{}:{}: {l}", path.display(), i + 1));
                    }
                }
            }
        }
    }
    let mut found = Vec::new();
    walk(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
        &mut found,
    );
    assert!(
        found.is_empty(),
        "tests in xtask's src never run (its [lib] has test = false); move them to tests/it/unit/:\n{}",
        found.join("\n")
    );
}
