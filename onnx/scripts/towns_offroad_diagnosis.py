#!/usr/bin/env python3
"""Where single cars leave the road on the unseen towns (the gate's towns part).

Drives the gate's single-car episodes of one town (the same spawns, routes,
waypoints every 20 m, light programme and 8 m/s target speed as
`evaluate.py gate`) through the library and classifies each car's first
off-road step by the route around it:

- **bend**: the route's heading turns by more than 0.3 rad between 10 m
  behind and 10 m ahead of the car's projection on it; then **inside** (the
  car is on the inner side of the bend: a corner cut) or **outside** (wide);
- **straight**: otherwise.

It also prints the car's distance to the route when it left the road, its
speed, the step, and the lateral offset of the cars still on the road at
steps 10/20/50/100 (drift). `--no-waypoints` / `--no-target-speed` drop that
condition (a diagnosis: the gate always gives both).

    build/pyenv/bin/python onnx/scripts/towns_offroad_diagnosis.py --model onnx/models/default.onnx \
        --town Town07 --episodes 80 --out onnx/eval/diagnosis/towns_offroad_Town07.json
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval import capi, gate, towns  # noqa: E402

BEND_RAD = 0.3
BEND_WINDOW_M = 10.0
DRIFT_STEPS = (10, 20, 50, 100)


def on_route(route, p):
    """(arc length of p's projection on the route, signed distance: + left, the route's bend around it)."""
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    a, d = route[:-1], np.diff(route, axis=0)
    t = np.clip(((p - a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-18), 0, 1)
    dist = np.linalg.norm(p - (a + d * t[:, None]), axis=1)
    k = int(np.argmin(dist))
    s = cum[k] + t[k] * seg[k]
    cross = d[k, 0] * (p[1] - a[k, 1]) - d[k, 1] * (p[0] - a[k, 0])
    turn = np.angle(np.exp(1j * (towns.heading_of(route, s + BEND_WINDOW_M)
                                 - towns.heading_of(route, max(0.0, s - BEND_WINDOW_M)))))
    return float(s), float(dist[k] * (1.0 if cross >= 0 else -1.0)), float(turn)


def kind_of(lateral, turn):
    if abs(turn) <= BEND_RAD:
        return "straight"
    return "inside" if np.sign(turn) == np.sign(lateral) else "outside"


def episode(m, model, town, idx, waypoints=True, target_speed=True, waypoint_every=None):
    spawns, lights, seed = gate.town_episode_setup(town, "single", idx, 1)
    car = spawns[0]
    if waypoint_every:   # denser (or sparser) waypoints along the same route, as far as the gate's last one
        n = int(round(np.linalg.norm(car.waypoints[-1] - car.state[:2]) / waypoint_every)) + 1
        car.waypoints = np.array([towns.point_at(car.route, waypoint_every * (j + 1)) for j in range(n)])
    sc = capi.Scene(model, m, seed=seed)
    i = sc.add_agent(gate.BODY, car.state, capi.MODE_MODEL)
    if waypoints:
        sc.set_waypoints(i, car.waypoints)
    if target_speed:
        sc.set_target_speed(i, gate.TARGET_SPEED)
    drift, first = {}, None
    for t in range(gate.STEPS):
        sc.set_lights(lights[t])
        sc.step()
        r = sc.reports()[0]
        s, lateral, turn = on_route(car.route, np.array([r.state.x, r.state.y]))
        if t + 1 in DRIFT_STEPS and first is None:
            drift[t + 1] = lateral
        if first is None and r.off_road_steps > 0:
            first = {"step": t + 1, "route_s": s, "lateral_m": lateral, "route_turn_rad": turn,
                     "speed": float(r.state.speed), "kind": kind_of(lateral, turn)}
    return {"episode": idx, "first_off_road": first, "lateral_on_road": drift}


def summary(rows):
    off = [r["first_off_road"] for r in rows if r["first_off_road"]]
    out = {"episodes": len(rows), "off_road": len(off),
           "kinds": {k: sum(1 for f in off if f["kind"] == k) for k in ("inside", "outside", "straight")}}
    if off:
        out["abs_lateral_m_median"] = float(np.median([abs(f["lateral_m"]) for f in off]))
        out["speed_median"] = float(np.median([f["speed"] for f in off]))
        out["step_median"] = float(np.median([f["step"] for f in off]))
    for k in DRIFT_STEPS:
        v = [abs(r["lateral_on_road"][k]) for r in rows if k in r["lateral_on_road"]]
        if v:
            out[f"abs_lateral_on_road_step{k}"] = {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--town", required=True, choices=towns.TOWNS)
    ap.add_argument("--episodes", type=int, default=80, help="the gate's first N single-car episodes of the town")
    ap.add_argument("--no-waypoints", action="store_true")
    ap.add_argument("--no-target-speed", action="store_true")
    ap.add_argument("--waypoint-every", type=float, default=None,
                    help="waypoints every this many metres along the route instead of the gate's 20 m")
    ap.add_argument("--out", default=None, help="JSON with every episode and the summary")
    a = ap.parse_args()
    _, m, _, _ = gate.town_env(a.town)
    model = gate._model(a.model)
    rows = [episode(m, model, a.town, i, not a.no_waypoints, not a.no_target_speed, a.waypoint_every) for i in range(a.episodes)]
    s = summary(rows)
    print(json.dumps(s, indent=1))
    if a.out:
        Path(a.out).write_text(json.dumps({"model": a.model, "town": a.town, "waypoints": not a.no_waypoints,
                                           "target_speed": not a.no_target_speed,
                                           "waypoint_every": a.waypoint_every, "summary": s, "episodes": rows},
                                          indent=1))


if __name__ == "__main__":
    main()
