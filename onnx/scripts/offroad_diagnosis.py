#!/usr/bin/env python3
"""How does a model leave the road in distribution? (issue 10's diagnosis)

    build/pyenv/bin/python onnx/scripts/offroad_diagnosis.py --model onnx/models/default.onnx \
        --data onnx/datasets/v1-8s --segments 150 --latent-scale 1 --out onnx/eval/diagnosis/NAME.json

Rolls the model out as the gate's in-distribution part does (8 s, no
condition, the others replayed, lights from the recording; every N-th
segment of the gate's 8 s list, one sample each) and, for every rollout
that leaves the road, compares the model with the recording at the first
off-road step. Each is put in one of three classes:

- not slowing: the model is > 5 m ahead of the recorded car and > 2 m/s
  faster (the recording stopped or slowed, for a light, a queue or a yield;
  the model drove on);
- near the path: within 1.6 m of the recorded path (corners cut, lane
  edges touched: lane keeping);
- off the path: farther (another manoeuvre than the recording, ending off
  road: a turn taken wide or a lane that is not there).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx"))
sys.path.insert(0, str(ROOT / "python"))

from citra_eval import capi, gate, indist  # noqa: E402

AHEAD_M, FASTER_MPS, NEAR_PATH_M = 5.0, 2.0, 1.6


def describe(traj, gt, t):
    """The model against the recording at step t (recorded frame at t)."""
    dx, dy = traj[t, 0] - gt[t, 0], traj[t, 1] - gt[t, 1]
    c, s = math.cos(gt[t, 2]), math.sin(gt[t, 2])
    ahead, left = c * dx + s * dy, -s * dx + c * dy
    to_path = float(np.min(np.hypot(gt[:, 0] - traj[t, 0], gt[:, 1] - traj[t, 1])))
    if ahead > AHEAD_M and traj[t, 3] > gt[t, 3] + FASTER_MPS:
        kind = "not slowing"
    elif to_path < NEAR_PATH_M:
        kind = "near the path"
    else:
        kind = "off the path"
    return {"step": int(t), "kind": kind, "ahead_m": float(ahead), "left_m": float(left), "to_path_m": to_path,
            "heading_error": float(np.angle(np.exp(1j * (traj[t, 2] - gt[t, 2])))),
            "speed_model": float(traj[t, 3]), "speed_recorded": float(gt[t, 3])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", default=str(ROOT / "onnx/datasets/v1"))
    ap.add_argument("--segments", type=int, default=150)
    ap.add_argument("--latent-scale", type=float, default=1.0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    os.environ["CITRA_EVAL_LATENT_SCALE"] = str(a.latent_scale)   # read by every capi.Scene
    root = Path(a.data).resolve()
    refs = gate.indist_lists(root)[80]
    refs = refs[:: max(1, len(refs) // a.segments)][: a.segments]
    lib = capi.Citra()
    model = lib.load_model(a.model)
    maps, segs = indist.MapCache(lib, root, **indist.trained_map_options(a.model)), indist.SegmentCache(root)
    rows = []
    for ref in refs:
        seg = segs.get(ref)
        m = maps.get(seg.map_path)
        prep = indist.prepare(seg, m, 80)
        traj, flags, _ = indist.rollout(model, m, prep, 80, indist.sample_seed(ref, 0))   # the gate's own rollout
        off_steps = np.nonzero(flags[:, 1])[0]
        first = int(off_steps[0]) if len(off_steps) else None
        turn = float(abs(np.angle(np.exp(1j * (prep.gt[-1, 2] - prep.gt[0, 2])))))
        row = {"segment": f"{ref[0]}#{ref[1]}", "off_road": first is not None, "recorded_turn_rad": turn}
        if first is not None:
            row.update(describe(traj, prep.gt, first))
        rows.append(row)
    off = [r for r in rows if r["off_road"]]
    kinds = {k: sum(r["kind"] == k for r in off) for k in ("not slowing", "near the path", "off the path")}
    summary = {"model": a.model, "data": str(root), "latent_scale": a.latent_scale, "segments": len(rows),
               "off_road": len(off), "kinds": kinds,
               "turning_segments": {"all": sum(1 for r in rows if r["recorded_turn_rad"] > 0.5),
                                    "off_road": sum(1 for r in off if r["recorded_turn_rad"] > 0.5)}}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
