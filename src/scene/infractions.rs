//! Per-step infraction checks: collisions, off-road, red-light violations,
//! and the events of their first steps.

use crate::geometry::{Aabb, OrientedBox, Vec2};
use crate::map::{LightState, Map};
use crate::scene::agent::{Agent, Infractions};
use crate::scene::events::{Event, EventKind};
use crate::scene::neighbours::AgentGrid;

/// An agent is off road when part of its box lies more than this far (metres)
/// outside the drivable area (TorchDriveEnv's threshold).
pub const OFF_ROAD_TOLERANCE: f64 = 0.5;

/// Fills every agent's `infractions` and `totals` for the current states,
/// and appends to `events` what began at this step (`step`): each pair of
/// boxes that overlaps now but did not at the last check (one event for
/// each of the two agents), each agent now off road that was on road, each
/// red light entered (once per light, even when its box enters two of the
/// light's stop lines at once).
pub fn check_all(map: &Map, lights: &[LightState], agents: &mut [&mut Agent], step: u64, events: &mut Vec<Event>) {
    let shapes: Vec<OrientedBox> = agents.iter().map(|a| a.shape()).collect();
    let overlaps = collisions(agents.iter().map(|a| a.id).collect::<Vec<_>>().as_slice(), &shapes);
    for ((a, shape), now) in agents.iter_mut().zip(&shapes).zip(overlaps) {
        let off_road = map.is_off_road(shape, OFF_ROAD_TOLERANCE);
        let (on_lines, red_lights) = stop_lines_crossed(map, lights, shape, &a.on_stop_lines);
        a.on_stop_lines = on_lines;
        let mut begun = 0;
        for &other in &now {
            // Both lists are sorted ascending.
            if a.overlapping.binary_search(&other).is_err() {
                events.push(Event { step, agent: a.id, kind: EventKind::Collision { other } });
                begun += 1;
            }
        }
        if off_road && !a.infractions.off_road {
            events.push(Event { step, agent: a.id, kind: EventKind::OffRoad });
            a.totals.off_road_events += 1;
        }
        for &light in &red_lights {
            events.push(Event { step, agent: a.id, kind: EventKind::RedLight { light } });
        }
        let red_light = !red_lights.is_empty();
        a.infractions = Infractions { collision: !now.is_empty(), collided_with: now.first().copied(), off_road, red_light };
        a.overlapping = now;
        a.totals.collision_events += begun;
        a.totals.collision_steps += a.infractions.collision as u64;
        a.totals.off_road_steps += off_road as u64;
        a.totals.red_light_violations += red_light as u64;
    }
}

/// For each box, the ids of the boxes it overlaps, ascending. A grid over
/// the boxes' centres with cells the size of the largest box gives each box
/// the few others near it (O(N) for a scene, crowded or not, where a sweep
/// along x tested every pair whose x-extents meet).
fn collisions(ids: &[u64], shapes: &[OrientedBox]) -> Vec<Vec<u64>> {
    let boxes: Vec<Aabb> = shapes.iter().map(|s| s.aabb()).collect();
    let centres: Vec<Vec2> = boxes.iter().map(|b| (b.min + b.max) * 0.5).collect();
    // Half the largest extent: two boxes whose extents meet have centres at
    // most this much beyond each other's box.
    let reach = boxes.iter().map(|b| (b.max.x - b.min.x).max(b.max.y - b.min.y) * 0.5).fold(0.0f64, f64::max);
    let grid = AgentGrid::new(&centres, (2.0 * reach).max(1.0));
    let mut hit: Vec<Vec<u64>> = vec![Vec::new(); shapes.len()];
    for i in 0..shapes.len() {
        grid.for_each_in(&boxes[i].expanded(reach), |j| {
            if j > i && boxes[i].intersects(&boxes[j]) && shapes[i].overlaps(&shapes[j]) {
                hit[i].push(ids[j]);
                hit[j].push(ids[i]);
            }
        });
    }
    for h in &mut hit {
        h.sort_unstable();
    }
    hit
}

/// Stop lines the box overlaps now, and the lights (ascending, each once)
/// of the red ones it entered while heading through them. Lines that lie
/// on one another count once, under the lowest light: a SUMO lane has a
/// light per outgoing link (straight, turn) and one stop line for each,
/// all at the lane's end, and a car that enters the lane's end on red runs
/// one red light, not one per link.
fn stop_lines_crossed(map: &Map, lights: &[LightState], shape: &OrientedBox, before: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let area = shape.aabb();
    let mut now = Vec::new();
    let mut entered: Vec<(usize, Vec2, Vec2)> = Vec::new();
    let forward = Vec2::from_angle(shape.heading);
    for (idx, s) in map.stop_lines_near_indexed(&area) {
        if !shape.intersects_segment(s.a, s.b) {
            continue;
        }
        now.push(idx);
        let is_red = lights.get(s.light).copied() == Some(LightState::Red);
        if is_red && !before.contains(&idx) && forward.dot(s.direction) > 0.0 {
            entered.push((s.light, s.a, s.b));
        }
    }
    entered.sort_unstable_by_key(|e| e.0);
    let same = |p: Vec2, q: Vec2| (p - q).norm() < 1e-3;
    let mut red: Vec<usize> = Vec::new();
    let mut kept: Vec<(Vec2, Vec2)> = Vec::new();
    for (light, a, b) in entered {
        if red.contains(&light) || kept.iter().any(|&(p, q)| (same(a, p) && same(b, q)) || (same(a, q) && same(b, p))) {
            continue;
        }
        red.push(light);
        kept.push((a, b));
    }
    (now, red)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collisions_match_every_pair_tested() {
        let mut x = 21u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        // Spread out, crowded, one long box among small ones, coincident boxes.
        for (n, side, long) in [(0usize, 1.0, false), (1, 1.0, false), (300, 400.0, false), (400, 30.0, false), (200, 60.0, true), (20, 0.0, false)] {
            let shapes: Vec<OrientedBox> = (0..n)
                .map(|i| OrientedBox {
                    center: Vec2::new(next() * side, next() * side),
                    heading: next() * 6.3,
                    length: if long && i == 7 { 45.0 } else { 2.0 + next() * 4.0 },
                    width: 1.0 + next() * 1.5,
                })
                .collect();
            let ids: Vec<u64> = (0..n as u64).map(|i| 10 + 3 * i).collect();
            let got = collisions(&ids, &shapes);
            for i in 0..n {
                let want: Vec<u64> = (0..n).filter(|&j| j != i && shapes[i].overlaps(&shapes[j])).map(|j| ids[j]).collect();
                assert_eq!(got[i], want, "n {n} side {side}: box {i}");
            }
        }
    }
}
