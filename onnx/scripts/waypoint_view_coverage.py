#!/usr/bin/env python3
"""How many of the in-distribution 4 s W/TS gate's waypoints a birdview of
another geometry would show at the start (model-free).

The gate's waypoint is the ego's recorded position 4 s on; with the standard
raster (64 x 64 at 0.6 m per pixel, the ego 44 rows from the top: 26.4 m
ahead) two thirds of them lie beyond the view when the rollout starts
(onnx/EVAL.md, "The 4 s W/TS gate and what the birdview shows"). Before
paying for a model trained on a longer view (a change of the model contract:
the raster is the model's metadata), this counts what each geometry would
gain on the same rollouts: the gate's moving egos, its selection and order.

    build/pyenv/bin/python onnx/scripts/waypoint_view_coverage.py --segments 600 --out FILE.json
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from citra_eval import capi, indist  # noqa: E402
from citra_eval.metrics import WAYPOINT_RADIUS  # noqa: E402

T = 40
SIZE = 64
# (ego_row, metres per pixel); the first is the standard raster.
GEOMETRIES = [(44, 0.6), (48, 0.6), (52, 0.6), (56, 0.6), (44, 0.75), (52, 0.75), (48, 0.8)]


def waypoint_offsets(root: Path, segments: int, lib) -> np.ndarray:
    """(ahead, left) of the 4 s waypoint in the first pose's frame, one row per moving ego."""
    rows = []
    for _, _, prep in indist.moving_egos(root, segments, indist.MapCache(lib, root), T):
        gt = prep.gt
        d = gt[-1, :2] - gt[0, :2]
        c, s = np.cos(gt[0, 2]), np.sin(gt[0, 2])
        rows.append((c * d[0] + s * d[1], -s * d[0] + c * d[1]))
    return np.array(rows)


def coverage(offsets: np.ndarray, ego_row: int, mpp: float, margin: float = 0.0) -> float:
    """Share of waypoints whose centre lies within `margin` metres of the view (64 x 64, ego centred across)."""
    ahead, left = offsets[:, 0], offsets[:, 1]
    inside = ((ahead <= ego_row * mpp + margin) & (ahead >= -(SIZE - ego_row) * mpp - margin)
              & (np.abs(left) <= SIZE / 2 * mpp + margin))
    return float(inside.mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="onnx/datasets/v1-8s")
    ap.add_argument("--segments", type=int, default=600)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    off = waypoint_offsets(Path(args.data), args.segments, capi.Citra())
    out = {"segments": len(off),
           "ahead_percentiles_m": dict(zip(["10", "25", "50", "75", "90"],
                                           np.percentile(off[:, 0], [10, 25, 50, 75, 90]).round(1).tolist())),
           "geometries": []}
    print(f"{len(off)} moving egos; waypoint ahead (m), percentiles 10/25/50/75/90: "
          f"{list(out['ahead_percentiles_m'].values())}")
    print("| ego row | m/px | ahead (m) | behind (m) | half width (m) | centre in view | disc touches view |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for row, mpp in GEOMETRIES:
        g = {"ego_row": row, "meters_per_pixel": mpp, "ahead_m": row * mpp, "behind_m": (SIZE - row) * mpp,
             "half_width_m": SIZE / 2 * mpp, "in_view": coverage(off, row, mpp),
             "disc_touches_view": coverage(off, row, mpp, WAYPOINT_RADIUS)}
        out["geometries"].append(g)
        print(f"| {row} | {mpp} | {g['ahead_m']:.1f} | {g['behind_m']:.1f} | {g['half_width_m']:.1f} | "
              f"{g['in_view']:.3f} | {g['disc_touches_view']:.3f} |")
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
