//! Every map the training data generator wrote loads. The dataset is not
//! committed: `make test` generates the quick one and points $CITRA_DATA at
//! it (the full one is onnx/datasets/v2, the default). Without a dataset the
//! test fails: it never passes without having run.

#[test]
fn all_generated_maps_load() {
    let root = std::env::var_os("CITRA_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("onnx/datasets/v2"));
    let dir = root.join("maps");
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| {
        panic!("{}: {e}: generate a dataset (onnx/scripts/make_dataset.py [--quick]) or set CITRA_DATA; make test does", dir.display())
    });
    let opts = citra::map::LoadOptions::default();
    let mut n = 0;
    for e in entries {
        let p = e.unwrap().path();
        let name = p.display().to_string();
        let map = if name.ends_with(".net.xml") {
            citra::map::sumo::load_file(&p, &opts)
        } else if name.ends_with(".osm") {
            citra::map::lanelet2::load_file(&p, &opts)
        } else {
            continue;
        };
        let map = map.unwrap_or_else(|e| panic!("{e}"));
        assert!(!map.drivable.is_empty(), "{name}");
        n += 1;
    }
    assert!(n > 0, "no maps in {}", dir.display());
    eprintln!("{n} maps loaded");
}
