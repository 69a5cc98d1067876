//! The checked-in header is what cbindgen generates from the crate now (so that CI needs no
//! cbindgen binary). `PP_BLESS=1 cargo test -p prescribed-embedded-c --test it header::` rewrites it.
#![allow(missing_docs, clippy::unwrap_used)]

use std::path::Path;

#[test]
fn the_header_is_up_to_date() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .unwrap()
        .write(&mut generated);
    let path = dir.join("include/prescribed_embedded.h");
    if std::env::var_os("PP_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let checked_in = std::fs::read(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "{} is out of date: PP_BLESS=1 cargo test -p prescribed-embedded-c --test it header::",
        path.display()
    );
}
