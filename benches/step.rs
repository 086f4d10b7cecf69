//! Step benchmark: scenes of 1, 10, 100 and 500 model-driven agents on a real
//! map, timed per agent-step for rendering, the model call, and kinematics
//! plus checks; peak memory; and memory over a long run.
//!
//!   cargo bench --bench step -- [--map FILE] [--model FILE] [--steps N] [--long N]
//!                               [--sizes 1,10,100] [--warmup STEPS] [--crowd METRES]
//!                               [--intra-threads N] [--no-spinning] [--parallel N]
//!
//! `--parallel N` (issue 15 item 6) instead steps N scenes of each size on
//! N threads at once, sharing one model (its session pool opens one
//! session per concurrent call), against the same scenes one after another
//! on one thread, and prints the throughput ratio in wall time: it needs N
//! free cores to mean anything.
//!
//! FILE ending in .net.xml is read as SUMO, .osm as Lanelet2 (CARLA towns:
//! add --left-handed), .json as our format. Steps on one thread, as the
//! targets are stated per core; `--intra-threads` gives ONNX Runtime more
//! (the model's citra_model_options). The per-part figures are the
//! stepping thread's CPU time (the step's own timings), robust to other
//! load on the machine; "model wall" is the model call's wall time, which
//! is what extra intra-op threads shorten (their CPU is not the thread's).

#[path = "support/mod.rs"]
mod support;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use citra::geometry::Vec2;

use citra::map::Map;
use citra::model::Model;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

struct Args {
    map: Option<PathBuf>,
    model: Option<PathBuf>,
    left_handed: bool,
    steps: usize,
    long: usize,
    sizes: Vec<usize>,
    warmup: usize,
    /// Spawn in a square of this side (metres) at the map's centre: a crowd.
    crowd: Option<f64>,
    session: citra::model::SessionOptions,
    parallel: usize,
}

fn args() -> Args {
    let mut a = Args { map: None, model: None, left_handed: false, steps: 50, long: 10_000, sizes: vec![1, 10, 100, 500], warmup: 5, crowd: None, session: Default::default(), parallel: 0 };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        match k.as_str() {
            "--map" => a.map = it.next().map(PathBuf::from),
            "--model" => a.model = it.next().map(PathBuf::from),
            "--left-handed" => a.left_handed = true,
            "--steps" => a.steps = it.next().and_then(|v| v.parse().ok()).unwrap_or(a.steps),
            "--long" => a.long = it.next().and_then(|v| v.parse().ok()).unwrap_or(a.long),
            "--intra-threads" => a.session.intra_op_threads = it.next().and_then(|v| v.parse().ok()).unwrap_or(1),
            "--no-spinning" => a.session.allow_spinning = false,
            "--parallel" => a.parallel = it.next().and_then(|v| v.parse().ok()).unwrap_or(2),
            "--crowd" => a.crowd = it.next().and_then(|v| v.parse().ok()),
            "--warmup" => a.warmup = it.next().and_then(|v| v.parse().ok()).unwrap_or(a.warmup),
            "--sizes" => a.sizes = it.next().map(|v| v.split(',').filter_map(|s| s.parse().ok()).collect()).unwrap_or(a.sizes),
            _ => {} // cargo bench passes --bench
        }
    }
    a
}

fn load_map(a: &Args) -> Arc<Map> {
    support::load_map(a.map.as_deref(), a.left_handed)
}

fn rss_kib(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines().find(|l| l.starts_with(field)).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0)
}

fn main() {
    let a = args();
    let map = load_map(&a);
    let model = Arc::new(match &a.model {
        Some(p) => Model::from_file_with(p, &a.session).unwrap_or_else(|e| panic!("{e}")),
        None => Model::default_model_with(&a.session).unwrap(),
    });
    println!("map: {} ({} polygons, {:.0} x {:.0} m)", map.source, map.drivable.len(), map.bounds.max.x - map.bounds.min.x, map.bounds.max.y - map.bounds.min.y);
    println!("model: {} (raster {}x{}x{}), ONNX Runtime {:?}", model.spec.variant, model.spec.raster.channels.len(), model.spec.raster.height, model.spec.raster.width, model.options);
    println!();
    if a.parallel > 0 {
        parallel(&a, &map, &model);
        return;
    }
    println!("| agents | render us/agent | model us/agent | model wall us/agent | kinematics+checks us/agent | total us/agent | step ms (CPU) | non-model share | peak RSS MiB |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &a.sizes {
        let mut scene = Scene::new(map.clone(), model.clone(), SceneConfig { seed: 1 });
        let area = match a.crowd {
            Some(side) => {
                let c = (map.bounds.min + map.bounds.max) * 0.5;
                citra::geometry::Aabb { min: c, max: c }.expanded(side / 2.0)
            }
            None => map.bounds,
        };
        for st in support::spawn_within(&map, n, n as u64, area) {
            scene.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
        }
        let n = scene.agent_count();
        // Warm-up: fills the tile cache around the agents and ONNX Runtime's buffers.
        for _ in 0..a.warmup {
            scene.step().unwrap();
        }
        let (mut r, mut m, mut mw, mut k) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..a.steps {
            let t = scene.step().unwrap();
            r += t.render_cpu;
            m += t.model_cpu;
            mw += t.model;
            k += t.kinematics_and_checks_cpu;
        }
        let cpu = r + m + k;
        let per = |v: f64| v / (a.steps * n) as f64 * 1e6;
        println!(
            "| {n} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.0}% | {:.0} |",
            per(r),
            per(m),
            per(mw),
            per(k),
            per(cpu),
            cpu / a.steps as f64 * 1e3,
            (r + k) / (r + m + k) * 100.0,
            rss_kib("VmHWM:") as f64 / 1024.0
        );
    }
    if a.long > 0 {
        let n = 100;
        let mut scene = Scene::new(map.clone(), model.clone(), SceneConfig { seed: 2 });
        for st in support::spawn(&map, n, 99) {
            scene.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
        }
        let mut marks = Vec::new();
        let respawn = support::spawn(&map, 1000, 7);
        let ids: Vec<u64> = scene.agents().map(|a| a.id).collect();
        let t0 = Instant::now();
        for s in 0..a.long {
            // Keep the traffic on the map: every 50 steps, agents that went off
            // road start again elsewhere with new controls.
            if s % 50 == 0 {
                for (k, id) in ids.iter().enumerate() {
                    if scene.agent(*id).unwrap().infractions.off_road {
                        let st = respawn[(s / 50 + k) % respawn.len()];
                        scene.set_state(*id, st).unwrap();
                        let ahead = Vec2::new(st.x + 30.0 * st.heading.cos(), st.y + 30.0 * st.heading.sin());
                        scene.set_waypoints(*id, &[ahead]).unwrap();
                        scene.set_target_speed(*id, if k % 2 == 0 { Some(4.0 + (k % 7) as f64) } else { None }).unwrap();
                    }
                }
            }
            scene.step().unwrap();
            if s == 999 || (s + 1) % (a.long / 5).max(1) == 0 {
                marks.push((s + 1, rss_kib("VmRSS:"), t0.elapsed().as_secs_f64()));
            }
        }
        println!();
        println!("long run: {} steps of {} agents ({} tiles cached)", a.long, scene.agent_count(), scene.tiles_cached());
        for (s, kib, t) in &marks {
            println!("  after {s:>6} steps: RSS {:.1} MiB, {:.2} ms/step so far", *kib as f64 / 1024.0, t / *s as f64 * 1e3);
        }
        if let (Some(first), Some(last)) = (marks.first(), marks.last()) {
            println!("  RSS growth after warm-up (step {} to {}): {:+.2}%", first.0, last.0, (last.1 as f64 / first.1 as f64 - 1.0) * 100.0);
        }
    }
}

/// N scenes stepped on N threads at once against the same N scenes stepped
/// one after another on this thread (same seeds: the same work).
fn parallel(a: &Args, map: &Arc<Map>, model: &Arc<Model>) {
    let k = a.parallel;
    let make = |n: usize, i: usize| {
        let mut scene = Scene::new(map.clone(), model.clone(), SceneConfig { seed: 1 + i as u64 });
        for st in support::spawn(map, n, (n + i) as u64) {
            scene.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
        }
        for _ in 0..a.warmup {
            scene.step().unwrap();
        }
        scene
    };
    println!("| agents per scene | scenes | one thread: agent-steps/s | {k} threads: agent-steps/s | ratio | sessions opened | RSS before / after the first parallel step, MiB |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &a.sizes {
        let mut scenes: Vec<Scene> = (0..k).map(|i| make(n, i)).collect();
        let agents: usize = scenes.iter().map(|s| s.agent_count()).sum();
        let t = Instant::now();
        for s in scenes.iter_mut() {
            for _ in 0..a.steps {
                s.step().unwrap();
            }
        }
        let one = t.elapsed().as_secs_f64();
        // One step at once first: opens the sessions the parallel calls need.
        let rss0 = rss_kib("VmRSS:");
        std::thread::scope(|sc| {
            for s in scenes.iter_mut() {
                sc.spawn(move || s.step().unwrap());
            }
        });
        let rss1 = rss_kib("VmRSS:");
        let t = Instant::now();
        std::thread::scope(|sc| {
            for s in scenes.iter_mut() {
                sc.spawn(move || {
                    for _ in 0..a.steps {
                        s.step().unwrap();
                    }
                });
            }
        });
        let many = t.elapsed().as_secs_f64();
        let work = (agents * a.steps) as f64;
        println!(
            "| {n} | {k} | {:.0} | {:.0} | {:.2}x | {} | {:.1} / {:.1} |",
            work / one,
            work / many,
            one / many,
            model.open_sessions(),
            rss0 as f64 / 1024.0,
            rss1 as f64 / 1024.0
        );
    }
}
