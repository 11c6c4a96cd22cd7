//! `include/mofusion.h` is what the pinned cbindgen makes of `src/capi/` today: a stale header
//! fails here (regenerate: `MOFUSION_WRITE_HEADER=1 cargo test -p mofusion-runtime --test header`).

use std::path::Path;

#[test]
fn the_committed_header_is_what_cbindgen_makes_of_the_sources() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/capi/mod.rs"))
        .generate()
        .expect("cbindgen parses src/capi");
    let mut made = Vec::new();
    bindings.write(&mut made);
    let path = dir.join("include/mofusion.h");
    if std::env::var_os("MOFUSION_WRITE_HEADER").is_some() {
        std::fs::write(&path, &made).unwrap();
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == made,
        "include/mofusion.h is stale: MOFUSION_WRITE_HEADER=1 cargo test -p mofusion-runtime --test header"
    );
}
