#!/usr/bin/env python3
"""Where a model misses the in-distribution 4 s W/TS targets (the gate's
`indist_waypoint_reach_4s` / `indist_target_speed_reach_4s` rollouts: one
waypoint at the ego's recorded position after 4 s, one target speed = its
recorded speed there), split by what the recording did over those 4 s:
accelerated (final speed > first + 1 m/s), slowed (< first - 1 m/s) or held.
For each model and group: waypoint and target-speed reach, and the mean of
(rollout's mean speed - recording's mean speed), so a model that reaches less
because it drives slower shows it. Each target-speed miss is split by its
side: still above a lower target at every step ("too fast": it slowed, not
enough) or below a higher one ("too slow"), with how far from the target it
ended (the median over misses). Each group is split again by whether the
waypoint lay inside the ego's birdview at the start ("in view") or beyond
it (the model cannot see it until it comes into view): the gate's waypoint is
the recorded position 4 s on, often farther than the raster shows ahead; and
each of those by whether the recording turns (heading change over 0.5 rad).

    build/pyenv/bin/python onnx/scripts/reach_diagnosis.py --models A.onnx B.onnx --segments 300 --out FILE.json
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from citra_eval import capi, indist  # noqa: E402
from citra_eval.metrics import WAYPOINT_RADIUS, speed_reached  # noqa: E402

T = 40


def heading_change(states) -> float:
    """Heading at the end minus at the start, wrapped into [-pi, pi)."""
    return (states[-1, 2] - states[0, 2] + np.pi) % (2 * np.pi) - np.pi


def turns(gt) -> bool:
    """Whether the recording's heading changes by more than 0.5 rad over the 4 s."""
    return abs(heading_change(gt)) > 0.5


def in_view_at_start(gt, raster) -> bool:
    """Whether the 4 s waypoint lies inside the birdview of the ego's first pose."""
    d = gt[-1, :2] - gt[0, :2]
    c, s = np.cos(gt[0, 2]), np.sin(gt[0, 2])
    ahead, left = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    mpp = raster.meters_per_pixel
    return (-(raster.height - raster.ego_row) * mpp <= ahead <= raster.ego_row * mpp
            and -(raster.width - raster.ego_col) * mpp <= -left <= raster.ego_col * mpp)


def group_of(gt) -> str:
    dv = gt[-1, 3] - gt[0, 3]
    return "accelerated" if dv > 1.0 else ("slowed" if dv < -1.0 else "held")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--data", default="onnx/datasets/v1-8s")
    ap.add_argument("--segments", type=int, default=300)
    ap.add_argument("--samples", type=int, default=1, help="rollouts per segment (the gate's seeds 0, 1, ...)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    lib = capi.Citra()
    root = Path(args.data)
    out = {"segments": 0, "models": {}}
    models = {p: lib.load_model(p) for p in args.models}
    raster = models[args.models[0]].info.raster
    rows = {p: [] for p in args.models}
    maps = indist.MapCache(lib, root, **indist.trained_map_options(args.models[0]))
    used = 0
    for ref, m, prep in indist.moving_egos(root, args.segments, maps, T):
        gt = prep.gt
        used += 1
        target = float(gt[-1, 3])
        for p, model in models.items():
            for k in range(args.samples):
                tr, _, _ = indist.rollout(model, m, prep, T, indist.sample_seed(ref, k), gt[-1, :2], target)
                d = np.linalg.norm(tr[1:, :2] - gt[-1, :2], axis=1)
                v = tr[1:, 3]
                rows[p].append({"group": group_of(gt), "w": bool((d <= WAYPOINT_RADIUS).any()),
                                "view": "in view" if in_view_at_start(gt, raster) else "out of view",
                                "turn": "turn" if turns(gt) else "straight",
                                "heading_ratio": float(heading_change(tr) / heading_change(gt)) if turns(gt) else None,
                                "closest": float(d.min()),
                                "ts": bool(speed_reached(v, target)),
                                "ts_side": "too fast" if v.min() > target else "too slow",
                                "ts_end_gap": float(abs(v[-1] - target)),
                                "dv": float(v.mean() - gt[1:, 3].mean())})
    out["segments"] = used
    for p, rs in rows.items():
        res = {}
        groups = [(g, None) for g in ["accelerated", "held", "slowed", "all"]]
        groups += [(g, (v,)) for g in ["accelerated", "held", "slowed", "all"] for v in ["in view", "out of view"]]
        groups += [("all", (v, t)) for v in ["in view", "out of view"] for t in ["turn", "straight"]]
        for g, split in groups:
            sel = [r for r in rs if (g == "all" or r["group"] == g)
                   and (split is None or (r["view"], r["turn"])[:len(split)] == split)]
            g = g if split is None else ", ".join((g,) + split)
            if sel:
                miss = [r for r in sel if not r["ts"]]
                res[g] = {"n": len(sel), "waypoint_reach": float(np.mean([r["w"] for r in sel])),
                          "target_speed_reach": float(np.mean([r["ts"] for r in sel])),
                          "mean_speed_minus_recorded": float(np.mean([r["dv"] for r in sel])),
                          "waypoint_closest_median_when_missed": float(np.median([r["closest"] for r in sel if not r["w"]]))
                          if any(not r["w"] for r in sel) else None,
                          # turning rollouts whose waypoint was missed: how much of the recorded turn the model made
                          "turn_made_median_when_missed": float(np.median(
                              [r["heading_ratio"] for r in sel if not r["w"] and r["heading_ratio"] is not None]))
                          if any(not r["w"] and r["heading_ratio"] is not None for r in sel) else None,
                          "ts_misses_too_fast": sum(r["ts_side"] == "too fast" for r in miss),
                          "ts_misses_too_slow": sum(r["ts_side"] == "too slow" for r in miss),
                          "ts_miss_end_gap_median": float(np.median([r["ts_end_gap"] for r in miss])) if miss else None}
        out["models"][p] = res
        print(p)
        for g, v in res.items():
            print(f"  {g:26s} n {v['n']:4d}  W {v['waypoint_reach']:.3f}  TS {v['target_speed_reach']:.3f}  "
                  f"mean speed - recorded {v['mean_speed_minus_recorded']:+.2f} m/s  TS misses: "
                  f"{v['ts_misses_too_fast']} too fast, {v['ts_misses_too_slow']} too slow, ended "
                  f"{v['ts_miss_end_gap_median'] or 0:.2f} m/s from the target (median)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
