#!/usr/bin/env python3
"""Why the in-distribution waypoint gate misses: the gate's 4 s W/TS rollouts,
each miss split by where the ego ended against its waypoint.

    build/pyenv/bin/python onnx/scripts/waypoint_misses.py --model onnx/models/default.onnx \
        --lists onnx/eval/gate/shipped_45a7cd1/ab28-oncoming_30000/lists.json --data onnx/datasets/v1-8s \
        --out onnx/eval/diagnosis/waypoint_misses_ab28-oncoming_30000.json

The gate (`evaluate.py gate`, in distribution, 4 s, W/TS) gives the ego its
recorded position at 4 s as a waypoint and its recorded speed there as a
target speed, and counts the waypoint reached when the ego comes within 2 m
of it at some step. For every rollout that never does, this script takes the
ego's closest approach and splits the offset from the waypoint into
along-track (in the recorded heading at 4 s: negative = short of it) and
lateral parts, and compares the distance the ego drove with the recorded
path's. The same segments, samples and seeds as the gate (its lists.json,
indist.sample_seed).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ONNX = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ONNX))

from citra_eval import capi, indist  # noqa: E402
from citra_eval.metrics import WAYPOINT_RADIUS  # noqa: E402

T = 40


def classify(traj: np.ndarray, gt: np.ndarray) -> dict:
    """One rollout [T, 4] against its recording [T, 4]."""
    wp, head = gt[-1, :2], gt[-1, 2]
    d = np.hypot(*(traj[:, :2] - wp).T)
    k = int(np.argmin(d))
    off = traj[k, :2] - wp
    fwd = np.array([np.cos(head), np.sin(head)])
    along, lateral = float(off @ fwd), float(off @ np.array([-fwd[1], fwd[0]]))
    path = lambda s: float(np.linalg.norm(np.diff(s[:, :2], axis=0), axis=1).sum())
    reached = bool(d.min() <= WAYPOINT_RADIUS)
    if reached:
        kind = "reached"
    elif abs(lateral) <= WAYPOINT_RADIUS:
        kind = "short" if along < 0 else "past"
    else:
        kind = "lateral"
    return {"kind": kind, "closest_m": float(d.min()), "along_m": along, "lateral_m": lateral,
            "path_m": path(traj), "recorded_path_m": path(gt), "end_speed": float(traj[-1, 3]),
            "target_speed": float(gt[-1, 3]), "start_speed": float(gt[0, 3]),
            "path_ratio": path(traj) / max(path(gt), 1e-6),
            "profile": profile(gt)}


def profile(gt: np.ndarray) -> str:
    """The recording's speed change over the 4 s: accelerating, decelerating (by more than 1 m/s) or steady."""
    dv = gt[-1, 3] - gt[0, 3]
    return "accelerating" if dv > 1.0 else "decelerating" if dv < -1.0 else "steady"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--lists", type=Path, required=True, help="a gate report's lists.json (its 4 s segments)")
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--samples", type=int, default=2, help="samples per segment (the gate: 2)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    refs = [tuple(r) for r in json.loads(a.lists.read_text())["indist_segments"]["4s"]]
    lib = capi.Citra()
    model = lib.load_model(a.model)
    maps = indist.MapCache(lib, a.data, **indist.trained_map_options(a.model))
    segs = indist.SegmentCache(a.data)
    rows = []
    for ref in refs:
        seg = segs.get(ref)
        m = maps.get(seg.map_path)
        prep = indist.prepare(seg, m, T)
        for k in range(a.samples):
            traj, _, _ = indist.rollout(model, m, prep, T, indist.sample_seed(ref, k), prep.gt[-1, :2],
                                        float(prep.gt[-1, 3]))
            rows.append(classify(traj, prep.gt))
    kinds = ["reached", "short", "past", "lateral"]
    misses = [r for r in rows if r["kind"] != "reached"]
    summary = {"model": str(a.model), "rollouts": len(rows), "segments": len(refs),
               "share": {k: sum(r["kind"] == k for r in rows) / len(rows) for k in kinds},
               "misses": {"n": len(misses),
                          "median_along_m": float(np.median([r["along_m"] for r in misses])) if misses else None,
                          "median_abs_lateral_m": float(np.median([abs(r["lateral_m"]) for r in misses])) if misses else None,
                          "median_path_ratio": float(np.median([r["path_ratio"] for r in misses])) if misses else None},
               "reached_median_path_ratio": float(np.median([r["path_ratio"] for r in rows if r["kind"] == "reached"]))}
    by_kind = {}
    for k in kinds[1:]:
        sel = [r for r in rows if r["kind"] == k]
        if sel:
            by_kind[k] = {"n": len(sel), "median_closest_m": float(np.median([r["closest_m"] for r in sel])),
                          "median_path_ratio": float(np.median([r["path_ratio"] for r in sel])),
                          "median_end_speed": float(np.median([r["end_speed"] for r in sel])),
                          "median_target_speed": float(np.median([r["target_speed"] for r in sel]))}
    summary["by_kind"] = by_kind
    # reach by the recording's speed profile: where the pace is lost
    summary["by_profile"] = {p: {"rollouts": sum(r["profile"] == p for r in rows),
                                 "reached": float(np.mean([r["kind"] == "reached" for r in rows if r["profile"] == p])),
                                 "short": float(np.mean([r["kind"] == "short" for r in rows if r["profile"] == p])),
                                 "median_path_ratio": float(np.median([r["path_ratio"] for r in rows if r["profile"] == p]))}
                             for p in ("accelerating", "steady", "decelerating") if any(r["profile"] == p for r in rows)}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
