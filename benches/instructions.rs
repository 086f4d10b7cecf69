//! Instruction counts per view, per model call and per agent-step: the
//! load-proof speed figures (issue 15). Run under callgrind by
//! scripts/bench_instructions.sh, which subtracts two runs with different
//! repetition counts so that loading, warm-up and process start cancel:
//!
//!   scripts/bench_instructions.sh [MAP] [AGENTS]    # or: make bench-instructions
//!
//! This binary only does the work:
//!   instructions --what render|model|step --agents N --reps K [--map FILE] [--left-handed] [--model FILE]

#[path = "support/mod.rs"]
mod support;

use std::path::PathBuf;
use std::sync::Arc;

use citra::model::{Model, StepInputs};
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn main() {
    let (mut what, mut agents, mut reps) = (String::from("step"), 100usize, 2usize);
    let (mut map_path, mut model_path, mut left_handed) = (None::<PathBuf>, None::<PathBuf>, false);
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        match k.as_str() {
            "--what" => what = it.next().expect("--what render|model|step"),
            "--agents" => agents = it.next().and_then(|v| v.parse().ok()).expect("--agents N"),
            "--reps" => reps = it.next().and_then(|v| v.parse().ok()).expect("--reps K"),
            "--map" => map_path = it.next().map(PathBuf::from),
            "--model" => model_path = it.next().map(PathBuf::from),
            "--left-handed" => left_handed = true,
            _ => {} // cargo bench passes --bench
        }
    }
    let map = support::load_map(map_path.as_deref(), left_handed);
    let model = Arc::new(match &model_path {
        Some(p) => Model::from_file(p).unwrap(),
        None => Model::default_model().unwrap(),
    });
    let mut scene = Scene::new(map.clone(), model.clone(), SceneConfig { seed: 1 });
    for st in support::spawn(&map, agents, agents as u64) {
        scene.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
    }
    let ids: Vec<u64> = scene.agents().map(|a| a.id).collect();
    for _ in 0..3 {
        scene.step().unwrap(); // warm-up: tiles around the agents, ONNX Runtime's buffers
    }
    let px = model.spec.raster.len();
    let mut bv = vec![0f32; px * ids.len()];
    match what.as_str() {
        "render" => {
            for _ in 0..reps {
                for (k, id) in ids.iter().enumerate() {
                    scene.render_birdview(*id, &mut bv[k * px..(k + 1) * px]).unwrap();
                }
            }
        }
        "model" => {
            let n = ids.len();
            for (k, id) in ids.iter().enumerate() {
                scene.render_birdview(*id, &mut bv[k * px..(k + 1) * px]).unwrap();
            }
            let (r, z) = (model.spec.recurrent_size, model.spec.latent_size);
            let h = vec![0.1f32; n * r];
            let noise: Vec<f32> = (0..n * z).map(|i| ((i * 37 % 17) as f32 - 8.0) / 8.0).collect();
            let speed = vec![5.0f32; n];
            let mask: Vec<f32> = (0..n).map(|i| (i % 2) as f32).collect();
            for _ in 0..reps {
                let inputs = StepInputs { n, birdview: &bv, recurrent_state: &h, latent_noise: &noise, speed: &speed, target_speed: &speed, target_speed_mask: &mask };
                std::hint::black_box(model.run(&inputs).unwrap());
            }
        }
        "step" => {
            for _ in 0..reps {
                scene.step().unwrap();
            }
        }
        other => panic!("--what {other}: expected render, model or step"),
    }
    println!("{what}: {} agents x {reps} reps", ids.len());
}
