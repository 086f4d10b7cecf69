//! Shared by the benches (step, instructions): the default map, the
//! deterministic spawns, and loading a map by its file ending.

use std::path::Path;
use std::sync::Arc;

use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::map::{LoadOptions, Map};

/// `path` by its ending (.net.xml SUMO, .osm Lanelet2, else our JSON), or
/// the generated grid when None.
pub fn load_map(path: Option<&Path>, left_handed: bool) -> Arc<Map> {
    let opts = LoadOptions { left_handed, ..Default::default() };
    let Some(p) = path else {
        eprintln!("no --map given: using a generated 1 km grid of 14 m roads");
        return Arc::new(grid());
    };
    let name = p.display().to_string();
    let m = if name.ends_with(".net.xml") {
        citra::map::sumo::load_file(p, &opts)
    } else if name.ends_with(".osm") {
        citra::map::lanelet2::load_file(p, &opts)
    } else {
        citra::map::json::load_file(p, &opts)
    };
    Arc::new(m.unwrap_or_else(|e| panic!("{e}")))
}

/// A 1 km grid of 14 m roads.
pub fn grid() -> Map {
    let mut parts = citra::map::MapParts::default();
    for k in 0..11 {
        let c = k as f64 * 100.0;
        let r = |x0: f64, y0: f64, x1: f64, y1: f64| vec![Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x1, y1), Vec2::new(x0, y1)];
        parts.drivable.push(r(0.0, c - 7.0, 1000.0, c + 7.0));
        parts.drivable.push(r(c - 7.0, 0.0, c + 7.0, 1000.0));
    }
    Map::new(parts, "grid", &LoadOptions::default()).unwrap()
}

/// Deterministic drivable spawn points, headings along the longer local axis.
pub fn spawn(map: &Map, n: usize, seed: u64) -> Vec<State> {
    spawn_within(map, n, seed, map.bounds)
}

/// [`spawn`] within `b` only (a crowd when `b` is small).
#[allow(dead_code)]
pub fn spawn_within(map: &Map, n: usize, seed: u64, b: citra::geometry::Aabb) -> Vec<State> {
    let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut next = || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 1_000_000 {
        tries += 1;
        let p = Vec2::new(b.min.x + next() * (b.max.x - b.min.x), b.min.y + next() * (b.max.y - b.min.y));
        if !map.is_drivable(p) {
            continue;
        }
        let heading = (next() * 4.0).floor() * std::f64::consts::FRAC_PI_2;
        out.push(State { x: p.x, y: p.y, heading, speed: 5.0 + 5.0 * next() });
    }
    out
}

