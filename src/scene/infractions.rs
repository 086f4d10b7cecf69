//! Per-step infraction checks: collisions, off-road, red-light violations.

use crate::geometry::{OrientedBox, Vec2};
use crate::map::{LightState, Map};
use crate::scene::agent::{Agent, Infractions};

/// An agent is off road when part of its box lies more than this far (metres)
/// outside the drivable area (TorchDriveEnv's threshold).
pub const OFF_ROAD_TOLERANCE: f64 = 0.5;

/// Fills every agent's `infractions` and `totals` for the current states.
pub fn check_all(map: &Map, lights: &[LightState], agents: &mut [&mut Agent]) {
    let shapes: Vec<OrientedBox> = agents.iter().map(|a| a.shape()).collect();
    let collided = collisions(agents.iter().map(|a| a.id).collect::<Vec<_>>().as_slice(), &shapes);
    for (k, a) in agents.iter_mut().enumerate() {
        let shape = shapes[k];
        let off_road = map.is_off_road(&shape, OFF_ROAD_TOLERANCE);
        let (on_lines, red_light) = stop_lines_crossed(map, lights, &shape, &a.on_stop_lines);
        a.on_stop_lines = on_lines;
        a.infractions = Infractions { collision: collided[k].is_some(), collided_with: collided[k], off_road, red_light };
        a.totals.collision_steps += a.infractions.collision as u64;
        a.totals.off_road_steps += off_road as u64;
        a.totals.red_light_violations += red_light as u64;
    }
}

/// For each box, the lowest id among the boxes it overlaps. Sweep along x so
/// only boxes whose x-extents meet are tested.
fn collisions(ids: &[u64], shapes: &[OrientedBox]) -> Vec<Option<u64>> {
    let boxes: Vec<_> = shapes.iter().map(|s| s.aabb()).collect();
    let mut order: Vec<usize> = (0..shapes.len()).collect();
    order.sort_by(|&a, &b| boxes[a].min.x.total_cmp(&boxes[b].min.x));
    let mut hit: Vec<Option<u64>> = vec![None; shapes.len()];
    let mut note = |i: usize, other: u64| {
        hit[i] = Some(hit[i].map_or(other, |h: u64| h.min(other)));
    };
    for (pos, &i) in order.iter().enumerate() {
        for &j in &order[pos + 1..] {
            if boxes[j].min.x > boxes[i].max.x {
                break;
            }
            if boxes[i].intersects(&boxes[j]) && shapes[i].overlaps(&shapes[j]) {
                note(i, ids[j]);
                note(j, ids[i]);
            }
        }
    }
    hit
}

/// Stop lines the box overlaps now, and whether it entered a red one while
/// heading through it.
fn stop_lines_crossed(map: &Map, lights: &[LightState], shape: &OrientedBox, before: &[usize]) -> (Vec<usize>, bool) {
    let area = shape.aabb();
    let mut now = Vec::new();
    let mut red = false;
    let forward = Vec2::from_angle(shape.heading);
    for (idx, s) in map.stop_lines_near_indexed(&area) {
        if !shape.intersects_segment(s.a, s.b) {
            continue;
        }
        now.push(idx);
        let is_red = lights.get(s.light).copied() == Some(LightState::Red);
        if is_red && !before.contains(&idx) && forward.dot(s.direction) > 0.0 {
            red = true;
        }
    }
    (now, red)
}
