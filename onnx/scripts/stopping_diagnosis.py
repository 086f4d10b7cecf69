#!/usr/bin/env python3
"""Where models stop, against where the recordings stop (issue 10's stopping precision).

Every validation segment (of each data root given) whose recorded ego drives (> 3 m/s at
its first frame) and stands (< 0.2 m/s over its last 1.5 s) at the end of 8 s is rolled
out through the library as the in-distribution gate does (ego by the model from its
first recorded state, z from the prior, everyone else replayed), two samples each. Each
stop is classed by what the recording stops for, at the frame it first falls below
0.3 m/s: a red stop line within 8 m ahead in its lane ("red"), else a car heading its way
within 12 m ahead ("queue"), else neither ("unexplained": it yields at a junction, to a
crossing car, before a lane change). Reported per class: how far past the recorded rest
point the model's ego ends (along the recorded final heading; + is past it), the share
still moving at 8 s, and the collision / red-light shares of the samples.

    onnx/scripts/stopping_diagnosis.py MODEL.onnx [MODEL.onnx ...] [--data ROOT ...] [--out FILE.md]

Runs in a Python with the citra package and onnxruntime (build/pyenv).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ONNX = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ONNX))

from citra_eval import capi  # noqa: E402
from citra_eval.indist import (MapCache, SegmentCache, prepare, rollout, sample_seed,  # noqa: E402
                               select_segments, trained_map_options)
from citra_train.conditions import ahead_in_lane  # noqa: E402

T = 80
CLASSES = ("red", "queue", "unexplained")


def stop_class(seg, gt) -> str:
    r = int(np.nonzero(gt[:, 3] >= 0.3)[0].max()) + 1          # first frame of the final rest
    x, y, h = gt[r, :3]
    if len(seg.light_pos):
        lp, red = seg.light_pos, seg.light_states[r] == 1
        if np.any(ahead_in_lane(x, y, h, lp[:, 0], lp[:, 1], lp[:, 2], 8.0, 1.8, np.pi / 4) & red):
            return "red"
    o, ok = seg.states[1:, r], seg.mask[1:, r]
    if np.any(ok & ahead_in_lane(x, y, h, o[:, 0], o[:, 1], o[:, 2], 12.0, 1.8, np.pi / 3)):
        return "queue"
    return "unexplained"


def diagnose(lib, model_path, roots, samples=2) -> dict:
    model = lib.load_model(model_path)
    rows = {c: [] for c in CLASSES}
    for root in roots:
        maps, segs = MapCache(lib, root, **trained_map_options(model_path)), SegmentCache(root)
        for ref in select_segments(root, 10 ** 9, seed=0):
            seg = segs.get(ref)
            if seg.states.shape[1] < T:
                continue
            gt = seg.states[0, :T]
            if gt[0, 3] < 3.0 or gt[-15:, 3].max() > 0.2:
                continue
            kind = stop_class(seg, gt)
            m = maps.get(seg.map_path)
            prep = prepare(seg, m, T)
            c, s = np.cos(gt[-1, 2]), np.sin(gt[-1, 2])
            for k in range(samples):
                tr, fl, _ = rollout(model, m, prep, T, sample_seed(ref, k))
                past = c * (tr[-1, 0] - gt[-1, 0]) + s * (tr[-1, 1] - gt[-1, 1])
                rows[kind].append((past, tr[-1, 3] > 0.5, fl[:, 0].any() or fl[:, 3].any(), fl[:, 2].any()))
    return {c: np.array(r, dtype=float).reshape(-1, 4) for c, r in rows.items()}


def table(results: dict, samples=2) -> list[str]:
    out = ["| model | stops for | segments | past the rest point, median (m) | past by > 1 m | still moving at 8 s | collision | red light |",
           "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, res in results.items():
        for c in CLASSES:
            r = res[c]
            if not len(r):
                continue
            out.append(f"| {name} | {c} | {len(r) // samples} | {np.median(r[:, 0]):+.2f} | {np.mean(r[:, 0] > 1):.2f} | "
                       f"{r[:, 1].mean():.2f} | {r[:, 2].mean():.2f} | {r[:, 3].mean():.2f} |")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--data", nargs="+", default=[str(ONNX / "datasets" / "v1-8s"), str(ONNX / "datasets" / "stops-v1")])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    lib = capi.Citra()
    results = {Path(m).stem: diagnose(lib, m, args.data) for m in args.models}
    lines = table(results)
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text("Validation segments of " + ", ".join(Path(d).name for d in args.data)
                                  + " whose ego drives and comes to rest (onnx/scripts/stopping_diagnosis.py); two samples each.\n\n"
                                  + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
