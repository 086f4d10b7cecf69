//! Instruction counts per view, per model call and per agent-step: the
//! load-proof speed figures (issue 15). Run under callgrind by
//! scripts/bench_instructions.sh, which subtracts two runs with different
//! repetition counts so that loading, warm-up and process start cancel:
//!
//!   scripts/bench_instructions.sh [MAP] [AGENTS]    # or: make bench-instructions
//!
//! This binary only does the work:
//!   instructions --what render|model|step --agents N --reps K [--map FILE] [--left-handed] [--model FILE] [--warmup STEPS]
//!
//! and, to check that a renderer change keeps the pictures (compare two
//! dumps with scripts/compare_birdviews.py):
//!   instructions --what dump --agents N --reps K --out FILE [--map FILE]
//! writes K rounds of every agent's birdview (f32, little-endian) at poses
//! that do not depend on the renderer: the spawn points shifted and turned
//! by the round, lights by the map's programs, a waypoint ahead of each.

#[path = "support/mod.rs"]
mod support;

use std::path::PathBuf;
use std::sync::Arc;

use citra::model::{Model, StepInputs};
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn main() {
    let (mut what, mut agents, mut reps) = (String::from("step"), 100usize, 2usize);
    let (mut map_path, mut model_path, mut left_handed) = (None::<PathBuf>, None::<PathBuf>, false);
    let mut out_path = None::<PathBuf>;
    let mut warmup = 3usize;
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        match k.as_str() {
            "--what" => what = it.next().expect("--what render|model|step"),
            "--agents" => agents = it.next().and_then(|v| v.parse().ok()).expect("--agents N"),
            "--reps" => reps = it.next().and_then(|v| v.parse().ok()).expect("--reps K"),
            "--map" => map_path = it.next().map(PathBuf::from),
            "--model" => model_path = it.next().map(PathBuf::from),
            "--left-handed" => left_handed = true,
            "--out" => out_path = it.next().map(PathBuf::from),
            "--warmup" => warmup = it.next().and_then(|v| v.parse().ok()).expect("--warmup N"),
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
    if what == "dump" {
        dump(&mut scene, &ids, reps, &out_path.expect("--what dump needs --out FILE"));
        return;
    }
    for _ in 0..warmup {
        scene.step().unwrap(); // warm-up: tiles around the agents, ONNX Runtime's buffers
    }
    let px = model.spec.raster.len();
    let mut bv = vec![0f32; px * ids.len()];
    match what.as_str() {
        "render" => measured_render(&mut scene, &ids, reps, px, &mut bv),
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
            let inputs = StepInputs { n, birdview: &bv, recurrent_state: &h, latent_noise: &noise, speed: &speed, target_speed: &speed, target_speed_mask: &mask };
            measured_model(&model, &inputs, reps);
        }
        "step" => measured_step(&mut scene, reps),
        other => panic!("--what {other}: expected render, model, step or dump"),
    }
    println!("{what}: {} agents x {reps} reps", ids.len());
}

// The script counts instructions inside the measured_* functions only
// (callgrind --toggle-collect), so that loading and warm-up, whose cost
// varies from run to run inside ONNX Runtime, stay out of the figures.

#[inline(never)]
fn measured_render(scene: &mut Scene, ids: &[u64], reps: usize, px: usize, bv: &mut [f32]) {
    for _ in 0..reps {
        for (k, id) in ids.iter().enumerate() {
            scene.render_birdview(*id, &mut bv[k * px..(k + 1) * px]).unwrap();
        }
    }
}

#[inline(never)]
fn measured_model(model: &Model, inputs: &StepInputs, reps: usize) {
    for _ in 0..reps {
        std::hint::black_box(model.run(inputs).unwrap());
    }
}

#[inline(never)]
fn measured_step(scene: &mut Scene, reps: usize) {
    for _ in 0..reps {
        scene.step().unwrap();
    }
}

/// Renders every agent at `rounds` sets of poses fixed by the spawn points
/// alone and writes the birdviews to `out`.
fn dump(scene: &mut Scene, ids: &[u64], rounds: usize, out: &std::path::Path) {
    use citra::geometry::Vec2;
    let starts: Vec<citra::kinematics::State> = ids.iter().map(|id| scene.agent(*id).unwrap().state).collect();
    if !scene.map().programs.is_empty() {
        scene.run_light_programs(true).unwrap();
    }
    let px = scene.raster().len();
    let mut bv = vec![0f32; px];
    let mut bytes = Vec::with_capacity(rounds * ids.len() * px * 4);
    for r in 0..rounds {
        for (k, id) in ids.iter().enumerate() {
            let s0 = starts[k];
            let turn = 0.37 * r as f64 + 0.11 * (k % 7) as f64;
            let shift = Vec2::from_angle(s0.heading) * (1.3 * r as f64);
            let st = citra::kinematics::State { x: s0.x + shift.x, y: s0.y + shift.y, heading: s0.heading + turn, speed: s0.speed };
            scene.set_state(*id, st).unwrap();
            let ahead = Vec2::new(st.x, st.y) + Vec2::from_angle(st.heading) * 9.0;
            scene.set_waypoints(*id, &[ahead]).unwrap();
        }
        for id in ids {
            scene.render_birdview(*id, &mut bv).unwrap();
            bytes.extend(bv.iter().flat_map(|v| v.to_le_bytes()));
        }
        scene.step().unwrap(); // the lights move on between rounds
    }
    std::fs::write(out, bytes).unwrap();
    println!("dump: {} agents x {rounds} rounds -> {}", ids.len(), out.display());
}
