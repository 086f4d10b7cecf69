//! The committed C header must be what cbindgen makes of src/capi today, and
//! its version macros must match Cargo.toml.

use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn generate() -> String {
    let config = cbindgen::Config::from_file(root().join("cbindgen.toml")).expect("cbindgen.toml");
    let mut out = Vec::new();
    // Only the C layer (src/capi/mod.rs and the modules it declares): the
    // safe core's items stay out of the header.
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(root().join("src/capi/mod.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut out);
    String::from_utf8(out).expect("utf-8 header")
}

#[test]
fn header_is_fresh() {
    let path = root().join("include/citra.h");
    let fresh = generate();
    if std::env::var_os("CITRA_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &fresh).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "include/citra.h is stale: regenerate with `CITRA_UPDATE_HEADER=1 cargo test --test header` and commit it"
    );
}

#[test]
fn version_macros_match_cargo() {
    let header = std::fs::read_to_string(root().join("include/citra.h")).unwrap();
    for (name, value) in [
        ("CITRA_VERSION_MAJOR", env!("CARGO_PKG_VERSION_MAJOR")),
        ("CITRA_VERSION_MINOR", env!("CARGO_PKG_VERSION_MINOR")),
        ("CITRA_VERSION_PATCH", env!("CARGO_PKG_VERSION_PATCH")),
    ] {
        let line = format!("#define {name} {value}");
        assert!(header.contains(&line), "header lacks `{line}`");
    }
    let v = unsafe { std::ffi::CStr::from_ptr(citra::capi::runtime::citra_version()) };
    assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}
