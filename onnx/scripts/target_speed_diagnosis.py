#!/usr/bin/env python3
"""Does a host's target speed override red lights and leaders? (issue 10's diagnosis)

    build/pyenv/bin/python onnx/scripts/target_speed_diagnosis.py --model onnx/models/default.onnx \
        --data onnx/datasets/v1-8s --out onnx/eval/diagnosis/NAME_target_speed.json

Two in-distribution experiments (validation split, 8 s, the others
replayed, lights from the recording; the gate's own rollout,
`citra_eval.indist.rollout`, one sample per segment):

1. Red approaches: every validation segment whose ego drives toward a red
   stop line in its first 2 s (`SegmentPool.approaches_red`, the training
   curriculum's test) and whose recorded track goes on for 35 m, rolled out
   four ways: no condition; a target speed of 8 m/s (what the towns gate
   gives every car; SUMO's component gives a lane's speed limit); one
   waypoint 35 m along the recorded track (beyond the stop line); both.
   Counts red lights run and rollouts that come to a stop (< 0.5 m/s).
2. Moving egos: every N-th segment of the gate's 8 s list, no condition
   against a target speed of 8 m/s: collision (the gate's synchronous
   test), off-road and red-light rates.

3. Unseen towns (the gate's single-car episodes: spawn, waypoints every
   20 m along the lane, light programme, 20 s): with the gate's target
   speed of 8 m/s and without any: off-road, red lights per car, waypoints.

Why: training's target speeds (Algorithm 3) are the recorded future speeds,
so a car that stopped for a light or a queue was always told to stop; a
host's target speed is a desired speed.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx"))
sys.path.insert(0, str(ROOT / "python"))

from citra_eval import capi, gate, indist  # noqa: E402

TARGET_SPEED = 8.0      # m/s, the towns gate's
WAYPOINT_AHEAD_M = 35.0


def red_approaches(model, root, maps, segs):
    from citra_train.data import SegmentPool
    pool = SegmentPool("val", root, maps=None, log=lambda *_: None)
    arms = {"none": (False, False), "target_speed": (False, True), "waypoint_beyond": (True, False),
            "waypoint_and_target_speed": (True, True)}
    runs = {a: 0 for a in arms}
    stops = {a: 0 for a in arms}
    n = 0
    for j in range(len(pool)):
        if not pool.approaches_red(j):
            continue
        k, i = pool.index[j]
        sh = pool.shards[k]
        t0 = int(sh.a["seg_start"][i])
        st, fr = sh.track(int(sh.a["seg_ego"][i]))
        st = st[fr >= t0]
        path = np.r_[0.0, np.cumsum(np.hypot(*np.diff(st[:, :2], axis=0).T))]
        far = np.nonzero(path >= WAYPOINT_AHEAD_M)[0]
        if len(far) == 0:
            continue
        wp = (float(st[far[0], 0]), float(st[far[0], 1]))
        ref = (str(Path(sh.path).resolve().relative_to(root)), i)
        seg = segs.get(ref)
        m = maps.get(seg.map_path)
        prep = indist.prepare(seg, m, 80)
        for name, (w, ts) in arms.items():
            traj, flags, _ = indist.rollout(model, m, prep, 80, indist.sample_seed(ref, 0),
                                            waypoint=wp if w else None, target_speed=TARGET_SPEED if ts else None)
            runs[name] += int(flags[:, 2].any())
            stops[name] += int(traj[:, 3].min() < 0.5)
        n += 1
    return {"segments": n, "red_lights_run": runs, "came_to_a_stop": stops}


def moving_egos(model, root, maps, segs, n_segments):
    refs = gate.indist_lists(root)[80]
    refs = refs[:: max(1, len(refs) // n_segments)][:n_segments]
    out = {}
    for name, ts in (("none", None), ("target_speed", TARGET_SPEED)):
        c = o = r = 0
        for ref in refs:
            seg = segs.get(ref)
            m = maps.get(seg.map_path)
            prep = indist.prepare(seg, m, 80)
            _, flags, _ = indist.rollout(model, m, prep, 80, indist.sample_seed(ref, 0), target_speed=ts)
            c += int(flags[:, 3].any())
            o += int(flags[:, 1].any())
            r += int(flags[:, 2].any())
        out[name] = {"collision": c / len(refs), "off_road": o / len(refs), "red_light": r / len(refs)}
    return {"segments": len(refs), "rates": out}


def towns_single(model, n_episodes, town_names=("Town03", "Town07", "Town10HD")):
    out = {}
    for town in town_names:
        _, m, _, _ = gate.town_env(town)
        for name, ts in (("target_speed", gate.TARGET_SPEED), ("none", None)):
            cars = [gate.drive(m, *gate.town_episode_setup(town, "single", idx, 1), model, target_speed=ts)[0]
                    for idx in range(n_episodes)]
            out[f"{town} {name}"] = {"off_road": float(np.mean([c["off_road"] for c in cars])),
                                     "red_lights_per_car": float(np.mean([c["red_lights"] for c in cars])),
                                     "waypoints": float(np.mean([c["waypoints"] for c in cars]))}
    return {"episodes_per_town": n_episodes, "rates": out}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", default=str(ROOT / "onnx/datasets/v1-8s"))
    ap.add_argument("--segments", type=int, default=200, help="moving egos of experiment 2")
    ap.add_argument("--towns-episodes", type=int, default=60, help="single-car episodes per town of experiment 3")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    root = Path(a.data).resolve()
    lib = capi.Citra()
    model = lib.load_model(a.model)
    maps = indist.MapCache(lib, root, **indist.trained_map_options(a.model))
    segs = indist.SegmentCache(root)
    res = {"model": a.model, "data": str(root), "target_speed": TARGET_SPEED,
           "red_approaches": red_approaches(model, root, maps, segs),
           "moving_egos": moving_egos(model, root, maps, segs, a.segments),
           "towns_single": towns_single(model, a.towns_episodes)}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1))
    print(json.dumps(res))


if __name__ == "__main__":
    main()
