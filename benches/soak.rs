//! Soak: a 100-agent scene stepped for a long time while agents are
//! continuously added and removed and their waypoints, target speeds and
//! control modes change. Checks, every step, that no state (kinematic or
//! recurrent) is NaN or infinite; samples resident memory and step time
//! every 1,000 steps; at the end asserts that RSS grew less than 1% after
//! warm-up and that the step time stayed flat.
//!
//! A libtest file (Cargo discovers it as a bench with the default harness, so
//! it needs no `[[bench]]` entry and `cargo test --all-targets` builds it;
//! its tests are `#[ignore]`d so normal runs skip them):
//!
//!   cargo test --release --bench soak -- --ignored soak_quick --nocapture   # 2,000 steps, ~1 min
//!   cargo test --release --bench soak -- --ignored soak_full --nocapture    # 100,000 steps, ~45 min
//!
//! `CITRA_SOAK_STEPS=N` overrides the number of steps, `CITRA_SOAK_LOG=FILE`
//! also writes the samples to FILE (one line per sample, flushed).

use std::io::Write;
use std::sync::Arc;
use std::time::Instant;

use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::map::{LoadOptions, Map, MapParts};
use citra::model::Model;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

const AGENTS: usize = 100;
/// Roads of the grid: every 100 m, 14 m wide, two lanes (centres at +-3.5 m).
const ROADS: usize = 11;
const SPAN: f64 = 1000.0;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 11
    }
    fn unit(&mut self) -> f64 {
        self.next() as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn grid() -> Map {
    let mut parts = MapParts::default();
    let r = |x0: f64, y0: f64, x1: f64, y1: f64| vec![Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x1, y1), Vec2::new(x0, y1)];
    for k in 0..ROADS {
        let c = k as f64 * 100.0;
        parts.drivable.push(r(0.0, c - 7.0, SPAN, c + 7.0));
        parts.drivable.push(r(c - 7.0, 0.0, c + 7.0, SPAN));
    }
    Map::new(parts, "soak grid", &LoadOptions::default()).unwrap()
}

/// A random lane position with the lane's heading (right-hand traffic).
fn spawn(rng: &mut Rng) -> State {
    let c = rng.below(ROADS) as f64 * 100.0;
    let along = 20.0 + rng.unit() * (SPAN - 40.0);
    let forward = rng.below(2) == 0;
    let speed = rng.unit() * 12.0;
    if rng.below(2) == 0 {
        // east-west road y = c: eastbound on y = c - 3.5
        let (y, heading) = if forward { (c - 3.5, 0.0) } else { (c + 3.5, std::f64::consts::PI) };
        State { x: along, y, heading, speed }
    } else {
        let (x, heading) = if forward { (c + 3.5, std::f64::consts::FRAC_PI_2) } else { (c - 3.5, -std::f64::consts::FRAC_PI_2) };
        State { x, y: along, heading, speed }
    }
}

fn thread_cpu() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn rss_kib() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0)
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    step: usize,
    rss_kib: u64,
    /// Mean wall and thread-CPU milliseconds per step over the window.
    wall_ms: f64,
    cpu_ms: f64,
    max_wall_ms: f64,
}

struct Soak {
    samples: Vec<Sample>,
    added: u64,
    removed: u64,
    controls: u64,
}

fn soak(steps: usize) -> Soak {
    // A sample every 1,000 steps (every 100 in short runs).
    let sample_every = if steps >= 20_000 { 1000 } else { 100 };
    let map = Arc::new(grid());
    let model = Arc::new(Model::from_file(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("onnx/models/fixture.onnx")).unwrap());
    let mut scene = Scene::new(map, model, SceneConfig { seed: 2026 });
    let mut rng = Rng(7);
    let mut ids: Vec<u64> = Vec::new();
    let (mut added, mut removed, mut controls) = (0u64, 0u64, 0u64);
    let add = |scene: &mut Scene, rng: &mut Rng, ids: &mut Vec<u64>| {
        let host = rng.below(10) == 0;
        let mode = if host { ControlMode::Host } else { ControlMode::Model };
        let cfg = AgentConfig { length: 3.5 + rng.unit() * 3.0, width: 1.6 + rng.unit() * 0.8, rear_axle_offset: 1.2 + rng.unit() * 0.6 };
        ids.push(scene.add_agent(cfg, spawn(rng), mode).unwrap());
    };
    for _ in 0..AGENTS {
        add(&mut scene, &mut rng, &mut ids);
        added += 1;
    }
    let log_path = std::env::var_os("CITRA_SOAK_LOG");
    let mut log = log_path.map(|p| std::fs::File::create(p).expect("CITRA_SOAK_LOG is writable"));
    let mut line = |s: String| {
        println!("{s}");
        if let Some(f) = log.as_mut() {
            let _ = writeln!(f, "{s}");
            let _ = f.flush();
        }
    };
    line(format!("soak: {steps} steps, {AGENTS} agents, fixture model, 1 km grid; sample every {sample_every} steps"));
    line("step agents rss_kib wall_ms_per_step cpu_ms_per_step max_wall_ms added removed controls".to_string());
    let mut samples = Vec::new();
    let (mut wall, mut max_wall) = (0.0f64, 0.0f64);
    let mut cpu0 = thread_cpu();
    for step in 1..=steps {
        // Churn: two random agents leave, and every agent that left the grid.
        for _ in 0..2 {
            let k = rng.below(ids.len());
            scene.remove_agent(ids.swap_remove(k)).unwrap();
            removed += 1;
        }
        let mut k = 0;
        while k < ids.len() {
            let s = scene.agent(ids[k]).unwrap().state;
            if !(-10.0..=SPAN + 10.0).contains(&s.x) || !(-10.0..=SPAN + 10.0).contains(&s.y) {
                scene.remove_agent(ids.swap_remove(k)).unwrap();
                removed += 1;
            } else {
                k += 1;
            }
        }
        while ids.len() < AGENTS {
            add(&mut scene, &mut rng, &mut ids);
            added += 1;
        }
        // Controls: new waypoints, target speeds set or cleared, modes switched, host agents moved.
        for _ in 0..5 {
            let id = ids[rng.below(ids.len())];
            let s = scene.agent(id).unwrap().state;
            let n = rng.below(6);
            let pts: Vec<Vec2> = (0..n)
                .map(|j| {
                    let d = 15.0 * (j + 1) as f64;
                    Vec2::new(s.x + d * s.heading.cos() + rng.unit() * 4.0 - 2.0, s.y + d * s.heading.sin() + rng.unit() * 4.0 - 2.0)
                })
                .collect();
            scene.set_waypoints(id, &pts).unwrap();
            let id = ids[rng.below(ids.len())];
            let target = if rng.below(4) == 0 { None } else { Some(rng.unit() * 20.0) };
            scene.set_target_speed(id, target).unwrap();
            controls += 2;
        }
        if rng.below(10) == 0 {
            let id = ids[rng.below(ids.len())];
            let mode = if rng.below(2) == 0 { ControlMode::Host } else { ControlMode::Model };
            scene.set_mode(id, mode).unwrap();
            controls += 1;
        }
        let host: Vec<(u64, State)> = scene.agents().filter(|a| a.mode == ControlMode::Host).map(|a| (a.id, a.state)).collect();
        for (id, mut s) in host {
            s.x += s.speed * 0.1 * s.heading.cos();
            s.y += s.speed * 0.1 * s.heading.sin();
            scene.set_state(id, s).unwrap();
        }
        let t0 = Instant::now();
        scene.step().unwrap_or_else(|e| panic!("step {step}: {e}"));
        let dt = t0.elapsed().as_secs_f64() * 1e3;
        wall += dt;
        max_wall = max_wall.max(dt);
        for a in scene.agents() {
            let s = a.state;
            assert!(
                s.x.is_finite() && s.y.is_finite() && s.heading.is_finite() && s.speed.is_finite() && a.recurrent.iter().all(|v| v.is_finite()),
                "step {step}: agent {} has a non-finite state {s:?}",
                a.id
            );
        }
        if step % sample_every == 0 || step == steps {
            let window = if step % sample_every == 0 { sample_every } else { step % sample_every };
            let cpu1 = thread_cpu();
            let s = Sample { step, rss_kib: rss_kib(), wall_ms: wall / window as f64, cpu_ms: (cpu1 - cpu0) * 1e3 / window as f64, max_wall_ms: max_wall };
            line(format!(
                "{} {} {} {:.2} {:.2} {:.1} {added} {removed} {controls}",
                s.step,
                scene.agent_count(),
                s.rss_kib,
                s.wall_ms,
                s.cpu_ms,
                s.max_wall_ms
            ));
            samples.push(s);
            cpu0 = cpu1;
            wall = 0.0;
            max_wall = 0.0;
        }
    }
    let r = Soak { samples, added, removed, controls };
    if let Some(summary) = summary(&r) {
        line(summary);
    }
    r
}

/// RSS growth and step-time ratio from the end of warm-up (10% of the run,
/// at least one sample) to the end.
fn figures(r: &Soak) -> Option<(Sample, Sample, f64, f64)> {
    let n = r.samples.len();
    if n < 2 {
        return None;
    }
    let warm = (n / 10).max(1).min(n - 1) - 1;
    let (a, b) = (r.samples[warm], r.samples[n - 1]);
    let growth = (b.rss_kib as f64 / a.rss_kib as f64 - 1.0) * 100.0;
    // Compare the mean CPU time per step of the first and last fifth after warm-up.
    let after = &r.samples[warm + 1..];
    let fifth = (after.len() / 5).max(1);
    let mean = |s: &[Sample]| s.iter().map(|x| x.cpu_ms).sum::<f64>() / s.len() as f64;
    let ratio = mean(&after[after.len() - fifth..]) / mean(&after[..fifth]);
    Some((a, b, growth, ratio))
}

fn summary(r: &Soak) -> Option<String> {
    let (a, b, growth, ratio) = figures(r)?;
    Some(format!(
        "summary: RSS {} KiB at step {} -> {} KiB at step {} ({growth:+.3}%); CPU ms/step last/first fifth after warm-up {ratio:.3}; {} added, {} removed, {} control changes; no non-finite state",
        a.rss_kib, a.step, b.rss_kib, b.step, r.added, r.removed, r.controls
    ))
}

fn steps(default: usize) -> usize {
    std::env::var("CITRA_SOAK_STEPS").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn check(r: &Soak, max_growth_pct: f64) {
    let (_, _, growth, ratio) = figures(r).expect("at least two samples");
    assert!(growth < max_growth_pct, "RSS grew {growth:.3}% after warm-up");
    // Thread CPU time is robust to other load; 1.5x leaves room for a shared machine.
    assert!(ratio < 1.5, "step time grew {ratio:.2}x");
}

/// 2,000 steps: the quick version (RSS bound 5%, since a short run is
/// dominated by allocator noise).
#[test]
#[ignore = "soak: run with --ignored (release build recommended)"]
fn soak_quick() {
    let r = soak(steps(2_000).max(200));
    check(&r, 5.0);
}

/// 100,000 steps of 100 agents (the soak).
#[test]
#[ignore = "soak: ~45 min in release"]
fn soak_full() {
    let r = soak(steps(100_000));
    check(&r, 1.0);
}
