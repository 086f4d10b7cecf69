//! The trained Control-ITRA model gives the same actions in the library as in
//! torch and Python onnxruntime (tests/golden/parity_control_itra.json, made by
//! onnx/scripts/make_parity_golden.py). Birdviews come from the formula
//! documented there; everything else is stored.

use citra::model::{Model, StepInputs};
use serde_json::Value;

const TOL: f32 = 1e-4;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn golden() -> Value {
    let path = root().join("tests/golden/parity_control_itra.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn floats(v: &Value, key: &str) -> Vec<f32> {
    v[key].as_array().unwrap_or_else(|| panic!("no array '{key}'")).iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

/// Must equal `birdview()` in onnx/scripts/make_parity_golden.py.
fn birdview(k: usize, n: usize, c: usize, h: usize, w: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * c * h * w);
    for r in 0..n {
        for ch in 0..c {
            for i in 0..h {
                for j in 0..w {
                    let u = (i * 37 + j * 11 + ch * 53 + r * 97 + k * 131) % 17;
                    let on = (i * 3 + j * 5 + ch * 7 + r + k) % 4 == 0;
                    out.push(if on { u as f32 / 16.0 } else { 0.0 });
                }
            }
        }
    }
    out
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn check(model: &Model, g: &Value, what: &str) {
    let s = &model.spec;
    assert_eq!(s.recurrent_size as u64, g["recurrent_size"].as_u64().unwrap(), "{what}");
    assert_eq!(s.latent_size as u64, g["latent_size"].as_u64().unwrap(), "{what}");
    assert_eq!(s.variant, g["variant"].as_str().unwrap(), "{what}");
    let (c, h, w) = (s.raster.channels.len(), s.raster.height as usize, s.raster.width as usize);
    for (k, b) in g["batches"].as_array().unwrap().iter().enumerate() {
        let n = b["n"].as_u64().unwrap() as usize;
        let bv = birdview(k, n, c, h, w);
        let (hs, z, v, ts, m) =
            (floats(b, "recurrent_state"), floats(b, "latent_noise"), floats(b, "speed"), floats(b, "target_speed"), floats(b, "target_speed_mask"));
        let out = model
            .run(&StepInputs { n, birdview: &bv, recurrent_state: &hs, latent_noise: &z, speed: &v, target_speed: &ts, target_speed_mask: &m })
            .unwrap();
        for src in ["ort", "torch"] {
            let da = max_diff(&out.action, &floats(b, &format!("{src}_action")));
            let dh = max_diff(&out.next_recurrent_state, &floats(b, &format!("{src}_next_recurrent_state")));
            assert!(da <= TOL, "{what}: batch {k}: action differs from {src} by {da}");
            assert!(dh <= TOL, "{what}: batch {k}: next_recurrent_state differs from {src} by {dh}");
        }
    }
}

#[test]
fn control_itra_matches_torch_and_onnxruntime() {
    let g = golden();
    let model = Model::from_file(&root().join(g["model"].as_str().unwrap())).unwrap();
    check(&model, &g, "control_itra.onnx");
}

#[test]
fn embedded_default_is_the_trained_control_itra() {
    let g = golden();
    let model = Model::default_model().unwrap();
    check(&model, &g, "embedded default model");
}

#[test]
fn masked_target_speed_is_ignored() {
    // With the mask at 0 the model must not depend on the target speed value.
    let g = golden();
    let model = Model::from_file(&root().join(g["model"].as_str().unwrap())).unwrap();
    let b = &g["batches"][1];
    let n = b["n"].as_u64().unwrap() as usize;
    let s = &model.spec;
    let bv = birdview(1, n, s.raster.channels.len(), s.raster.height as usize, s.raster.width as usize);
    let (hs, z, v, m) = (floats(b, "recurrent_state"), floats(b, "latent_noise"), floats(b, "speed"), floats(b, "target_speed_mask"));
    assert!(m.iter().all(|x| *x == 0.0));
    let run = |ts: &[f32]| {
        model.run(&StepInputs { n, birdview: &bv, recurrent_state: &hs, latent_noise: &z, speed: &v, target_speed: ts, target_speed_mask: &m }).unwrap()
    };
    let a = run(&vec![0.0; n]);
    let c = run(&vec![30.0; n]);
    assert_eq!(a.action, c.action);
    assert_eq!(a.next_recurrent_state, c.next_recurrent_state);
}
