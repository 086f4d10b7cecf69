//! Every map the training data generator wrote loads (skipped when the
//! dataset has not been generated: it is not committed).

#[test]
fn all_generated_maps_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("onnx/datasets/v1/maps");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        eprintln!("skipped: {} not generated", dir.display());
        return;
    };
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
    eprintln!("{n} maps loaded");
}
