//! Location-query benchmark: nearest lane to a pose, and the step's
//! on-road test for a point and for a car's box, per query on one thread
//! (thread CPU time: the machine may be busy with other work). Target for
//! the per-step queries: <= 2 us on a CARLA town.
//!
//!   cargo bench --bench lanes -- [--map FILE] [--left-handed] [--queries N]
//!
//! Without --map: CARLA Town01 (tests/fixtures/maps/carla_Town01.net.xml).
//! FILE ending in .osm is read as Lanelet2, .json as our format, else SUMO.

use std::hint::black_box;
use std::path::PathBuf;

use citra::geometry::{OrientedBox, Vec2};
use citra::map::{LoadOptions, Map};

fn thread_cpu() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn load(path: &PathBuf, left_handed: bool) -> Map {
    let opts = LoadOptions { left_handed, ..Default::default() };
    let name = path.display().to_string();
    let m = if name.ends_with(".osm") {
        citra::map::lanelet2::load_file(path, &opts)
    } else if name.ends_with(".json") {
        citra::map::json::load_file(path, &opts)
    } else {
        citra::map::sumo::load_file(path, &opts)
    };
    m.unwrap_or_else(|e| panic!("{e}"))
}

/// Poses near the lanes, as agents would be: a random lane and arc
/// position, up to 2 m sideways, heading within 0.3 rad of the lane's.
fn poses(map: &Map, n: usize) -> Vec<(Vec2, f64)> {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let lane = ((next() * map.lanes.len() as f64) as usize).min(map.lanes.len() - 1);
            let (p, h) = map.lane_pose_at(lane, next() * map.lane_length(lane)).unwrap();
            let side = Vec2::from_angle(h).perp() * ((next() * 2.0 - 1.0) * 2.0);
            (p + side, h + (next() * 2.0 - 1.0) * 0.3)
        })
        .collect()
}

/// Per-query seconds of `f` over the poses (best of 3 passes).
fn time(poses: &[(Vec2, f64)], mut f: impl FnMut(Vec2, f64) -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t0 = thread_cpu();
        let mut acc = 0.0;
        for &(p, h) in poses {
            acc += f(p, h);
        }
        black_box(acc);
        best = best.min((thread_cpu() - t0) / poses.len() as f64);
    }
    best
}

fn main() {
    let mut map_path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/maps/carla_Town01.net.xml"));
    let (mut left_handed, mut n) = (false, 200_000usize);
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        match k.as_str() {
            "--map" => map_path = it.next().map(PathBuf::from).unwrap_or(map_path),
            "--left-handed" => left_handed = true,
            "--queries" => n = it.next().and_then(|v| v.parse().ok()).unwrap_or(n),
            _ => {} // cargo bench passes --bench
        }
    }
    let t0 = std::time::Instant::now();
    let map = load(&map_path, left_handed);
    let segments: usize = map.lanes.iter().map(|l| l.centre.len() - 1).sum();
    println!("map: {} ({} lanes, {segments} centre-line segments, loaded in {:.1} ms)", map.source, map.lanes.len(), t0.elapsed().as_secs_f64() * 1e3);
    assert!(!map.lanes.is_empty(), "the map has no lanes");
    let poses = poses(&map, n);
    let us = |s: f64| s * 1e6;
    let near = time(&poses, |p, h| map.nearest_lane(p, h, std::f64::consts::FRAC_PI_2).map_or(0.0, |l| l.s));
    let any = time(&poses, |p, h| map.nearest_lane(p, h, std::f64::consts::PI).map_or(0.0, |l| l.s));
    let point = time(&poses, |p, _| map.is_point_off_road(p, 0.5) as u8 as f64);
    let boxed = time(&poses, |p, h| map.is_off_road(&OrientedBox { center: p, heading: h, length: 4.5, width: 1.9 }, 0.5) as u8 as f64);
    println!("{n} poses within 2 m of a lane centre, per query (thread CPU time, best of 3):");
    println!("  nearest lane, heading within pi/2   {:7.3} us", us(near));
    println!("  nearest lane, any heading           {:7.3} us", us(any));
    println!("  point on road (step's test)         {:7.3} us", us(point));
    println!("  4.5 x 1.9 m box on road (step's)    {:7.3} us", us(boxed));
}
