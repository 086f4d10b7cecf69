#!/usr/bin/env python3
"""What kind of collisions the model's cars have in the gate's 50-car town scenes.

Drives the gate's multi-car episodes (the same spawns, routes, waypoints every
20 m, light programmes and 8 m/s target speed as `evaluate.py gate`, every car
model-driven) through the library and classifies each collision the library
reports (a COLLISION event: a pair's boxes begin to overlap) by the two cars'
states at that step, from the first car's point of view:

- **same direction** (headings within 0.5 rad): **hits the car ahead** (the
  other's centre is ahead of this car's) or **hit from behind**; per pair one
  of each, so the pairs are counted once, as "rear-end", with the striker's
  and the struck car's speeds;
- **head-on** (headings more than 2.6 rad apart);
- **crossing** (anything between: junctions, merges, lane changes into a car).

It also says how many collisions involve a car that stands (< 0.5 m/s), in
how many the striker was at least 2 m/s faster than the car it hit, and for
each car of a pair how far it was from its own route (signed, + left) and
whether the route bends there (towns_offroad_diagnosis.on_route): a car
more than 1.5 m from its route has left its lane (or, after its last
waypoint, its route); and whether it lies in an **oncoming lane** by the
map (the nearest lane centre within 1.5 m runs against its heading by more
than 2 rad, and no lane centre within 1.5 m runs its way). For a pair where one car
has, **blocked**: whether that car had, 2 s before, another car ahead on its
route (within 25 m along it, 1.5 m of it) going at least 1 m/s slower: a
pass attempted into the other lane.

    build/pyenv/bin/python onnx/scripts/collision_diagnosis.py --model onnx/models/default.onnx \
        --scenes 4 --out onnx/eval/diagnosis/collisions_towns.json
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra import EventKind  # noqa: E402
from citra_eval import capi, gate, towns  # noqa: E402
from towns_offroad_diagnosis import BEND_RAD, on_route  # noqa: E402

SAME_RAD = 0.5
HEAD_ON_RAD = 2.6
STANDING = 0.5   # m/s
FASTER = 2.0     # m/s
OUT_OF_LANE = 1.5  # m from the car's own route
LOOK_BACK = 20     # steps (2 s)
ONCOMING_RAD = 2.0
AHEAD_M = 25.0


def classify(a, b):
    """(kind, striker state, struck state) of a pair's collision; a, b: (x, y, heading, speed)."""
    dpsi = abs(np.angle(np.exp(1j * (b[2] - a[2]))))
    if dpsi <= SAME_RAD:
        ahead = (b[0] - a[0]) * np.cos(a[2]) + (b[1] - a[1]) * np.sin(a[2]) > 0
        return ("rear-end",) + ((a, b) if ahead else (b, a))
    if dpsi >= HEAD_ON_RAD:
        return "head-on", a, b
    return "crossing", a, b


def was_blocked(me, route, states):
    """Whether `me` had a car ahead on its route, slower by 1 m/s, in `states` (id -> state)."""
    s_me, lat_me, _ = on_route(route, np.array(states[me][:2]))
    if abs(lat_me) > OUT_OF_LANE:
        return False   # already out of its lane then
    for k, o in states.items():
        if k == me or np.hypot(o[0] - states[me][0], o[1] - states[me][1]) > AHEAD_M + 5:
            continue
        s_o, lat_o, _ = on_route(route, np.array(o[:2]))
        if 0 < s_o - s_me <= AHEAD_M and abs(lat_o) <= OUT_OF_LANE and o[3] <= states[me][3] - 1.0:
            return True
    return False


def in_oncoming_lane(m, state):
    """Whether the map says the pose is in a lane that runs against it (and in none that runs its way)."""
    x, y, h = (float(v) for v in state[:3])
    near = m.nearest_lane(x, y, h)
    own = m.nearest_lane(x, y, h, max_heading_difference=ONCOMING_RAD)
    return bool(near is not None and abs(near.lateral_offset) <= OUT_OF_LANE and abs(near.heading_difference) > ONCOMING_RAD
                and (own is None or abs(own.lateral_offset) > OUT_OF_LANE))


def scene(m, model, town, idx, n_cars):
    spawns, lights, seed = gate.town_episode_setup(town, "multi", idx, n_cars)
    sc = capi.Scene(model, m, seed=seed)
    ids = []
    for s in spawns:
        i = sc.add_agent(gate.BODY, s.state, capi.MODE_MODEL)
        sc.set_waypoints(i, s.waypoints)
        sc.set_target_speed(i, gate.TARGET_SPEED)
        ids.append(i)
    route = {i: s.route for i, s in zip(ids, spawns)}
    seen, rows, past = set(), [], []
    for t in range(gate.STEPS):
        sc.set_lights(lights[t])
        sc.step()
        reps = sc.reports()
        st = {r.id: (r.state.x, r.state.y, r.state.heading, r.state.speed) for r in reps}
        left_wp = {r.id: r.waypoints_total - r.waypoints_reached for r in reps}
        past = (past + [st])[-(LOOK_BACK + 1):]
        ev = [e for e in sc.scene.events() if e.kind == EventKind.COLLISION]
        if not ev:
            continue
        for e in ev:
            pair = tuple(sorted((e.agent, e.other_agent)))
            if pair in seen:
                continue
            seen.add(pair)
            kind, s1, s2 = classify(np.array(st[pair[0]]), np.array(st[pair[1]]))
            where = []
            for k in pair:
                _, lateral, turn = on_route(route[k], np.array(st[k][:2]))
                where.append({"lateral_m": round(lateral, 2), "bend": bool(abs(turn) > BEND_RAD),
                              "oncoming_lane": in_oncoming_lane(m, st[k]),
                              "waypoints_left": int(left_wp.get(k, 0))})
            out = max(range(2), key=lambda j: abs(where[j]["lateral_m"]))
            blocked = None
            if abs(where[out]["lateral_m"]) > OUT_OF_LANE:
                blocked = was_blocked(pair[out], route[pair[out]], past[0])
            rows.append({"town": town, "scene": idx, "step": t + 1, "kind": kind,
                         "speeds": [round(float(s1[3]), 2), round(float(s2[3]), 2)], "cars": where,
                         "blocked": blocked})
    return rows, len(ids)


def summary(rows, cars):
    out = {"cars": cars, "pairs": len(rows), "pairs_per_100_cars": round(100.0 * len(rows) / max(1, cars), 2)}
    for k in ("rear-end", "crossing", "head-on"):
        r = [x for x in rows if x["kind"] == k]
        out[k] = {"pairs": len(r)}
        if r:
            sp = np.array([x["speeds"] for x in r])
            out[k]["one_standing"] = int((sp.min(1) < STANDING).sum())
            out[k]["median_speeds"] = [float(np.median(sp[:, 0])), float(np.median(sp[:, 1]))]
            out_of_lane = [sum(abs(c["lateral_m"]) > OUT_OF_LANE for c in x["cars"]) for x in r]
            out[k]["cars_out_of_lane"] = {n: int(sum(o == n for o in out_of_lane)) for n in (0, 1, 2)}
            out[k]["in_a_bend"] = int(sum(any(c["bend"] for c in x["cars"]) for x in r))
            out[k]["blocked_before"] = int(sum(bool(x["blocked"]) for x in r))
            out[k]["one_in_an_oncoming_lane"] = int(sum(any(c["oncoming_lane"] for c in x["cars"]) for x in r))
            out[k]["waypoints_left_both"] = int(sum(all(c["waypoints_left"] > 0 for c in x["cars"]) for x in r))
            if k == "rear-end":
                out[k]["striker_faster_by_2"] = int((sp[:, 0] - sp[:, 1] >= FASTER).sum())
                out[k]["struck_standing"] = int((sp[:, 1] < STANDING).sum())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--towns", default=",".join(towns.TOWNS))
    ap.add_argument("--scenes", type=int, default=gate.SIZES["full"]["scenes_per_town"],
                    help="the gate's first N 50-car scenes of each town")
    ap.add_argument("--cars", type=int, default=50)
    ap.add_argument("--out", default=None, help="JSON with every collision and the summary")
    a = ap.parse_args()
    model = gate._model(a.model)
    rows, cars = [], 0
    for town in a.towns.split(","):
        _, m, _, _ = gate.town_env(town)
        for i in range(a.scenes):
            r, n = scene(m, model, town, i, a.cars)
            rows += r
            cars += n
    s = summary(rows, cars)
    print(json.dumps(s, indent=1))
    if a.out:
        Path(a.out).write_text(json.dumps({"model": a.model, "towns": a.towns, "scenes_per_town": a.scenes,
                                           "summary": s, "collisions": rows}, indent=1))


if __name__ == "__main__":
    main()
