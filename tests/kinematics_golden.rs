//! Golden vectors shared with the torch mirror of the kinematics
//! (onnx/citra_train/kinematics.py reads the same file). Regenerate with
//! CITRA_UPDATE_GOLDEN=1 cargo test --test kinematics_golden.

use citra::kinematics::{inverse, step, Action, State};

const DT: f64 = 0.1;
const MAX_SPEED: f64 = 40.0;

fn cases() -> Vec<(State, Action, f64)> {
    let mut out = Vec::new();
    let mut k = 0u32;
    for &speed in &[0.0, 0.2, 3.0, 13.9, 39.95] {
        for &acc in &[-8.0, -1.0, 0.0, 2.5, 4.0] {
            for &steer in &[-0.5, -0.05, 0.0, 0.2] {
                k += 1;
                let heading = -3.1 + 0.37 * k as f64 % 6.2;
                let lr = 1.0 + (k % 5) as f64 * 0.4;
                out.push((State { x: 10.0 * k as f64 - 300.0, y: -5.5 * k as f64, heading, speed }, Action { acceleration: acc, steering: steer }, lr));
            }
        }
    }
    out
}

#[test]
fn golden_vectors_hold() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/kinematics.json");
    let rows: Vec<serde_json::Value> = cases()
        .into_iter()
        .map(|(s, a, lr)| {
            let n = step(s, a, lr, DT, MAX_SPEED);
            let back = inverse(s, n, lr, DT);
            serde_json::json!({
                "state": [s.x, s.y, s.heading, s.speed],
                "action": [a.acceleration, a.steering],
                "lr": lr,
                "next": [n.x, n.y, n.heading, n.speed],
                "inverse": [back.acceleration, back.steering],
            })
        })
        .collect();
    let doc = serde_json::json!({"dt": DT, "max_speed": MAX_SPEED, "cases": rows});
    if std::env::var_os("CITRA_UPDATE_GOLDEN").is_some() {
        std::fs::write(path, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
        return;
    }
    let committed: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let (a, b) = (committed["cases"].as_array().unwrap(), doc["cases"].as_array().unwrap());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        for key in ["next", "inverse"] {
            for (p, q) in x[key].as_array().unwrap().iter().zip(y[key].as_array().unwrap()) {
                assert!((p.as_f64().unwrap() - q.as_f64().unwrap()).abs() < 1e-9, "{key}: {x} vs {y}");
            }
        }
    }
}
