#!/usr/bin/env python3
"""The wrong-side term on the recorded tracks themselves, per oncoming plane.

    CITRA_LIB=target/release/libcitra.so onnx/.venv-train/bin/python onnx/scripts/oncoming_on_recordings.py \
        --data onnx/datasets/v1-8s --segments 200 --out onnx/eval/diagnosis/oncoming_on_recordings.json

Renders each of N fixed training segments at its recorded ego states
(every 4th frame) once per plane (`oncoming_lanes`: the last drawn lane
shows where lanes overlap; `oncoming_lanes_net`: their net direction) and
evaluates the training loss's wrong-side term (`rollout.oncoming_penalty`)
at the recorded next box. A recorded car drives on its own side, so what a
plane makes of the recordings is what its loss would push real driving
away from: the smaller, the less it fights correct driving (turns through
junctions above all). Printed: the mean term, the share of segments whose
term reaches 0.5 at some frame, and the same for segments whose ego turns
(`SegmentPool.ego_turns`) and for the others.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx"))
sys.path.insert(0, str(ROOT / "python"))

from citra_train.data import SceneBatch, SegmentPool  # noqa: E402
from citra_train.render import CHANNELS, MapCache  # noqa: E402
from citra_train.rollout import box_corners_px, oncoming_penalty  # noqa: E402

PLANES = ("oncoming_lanes", "oncoming_lanes_net")
EVERY, T = 4, 40


def measure(pool, segs, plane):
    maps = MapCache(pool.maps.root, channels=list(CHANNELS) + [plane])
    per_seg, peak = [], []
    for k in range(0, len(segs), 16):
        part = segs[k:k + 16]
        b = SceneBatch(part, maps, T=T + 1)
        gt = torch.as_tensor(b.ego_gt(), dtype=torch.float64)
        dims = torch.as_tensor(b.ego_dims(), dtype=torch.float64)
        terms = []
        for t in range(0, T, EVERY):
            bv = torch.from_numpy(b.render(t, gt[:, t].numpy()))
            corners = box_corners_px(gt[:, t], gt[:, t + 1], dims[:, 0], dims[:, 1])
            plane = bv[:, -1].double()
            terms.append(torch.stack([oncoming_penalty(plane[i:i + 1], corners[i:i + 1]) for i in range(len(part))]))
        terms = torch.stack(terms, 1)      # [B, frames]
        per_seg += terms.mean(1).tolist()
        peak += terms.max(1).values.tolist()
    return np.array(per_seg), np.array(peak)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True)
    p.add_argument("--segments", type=int, default=200)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    torch.set_num_threads(1)
    maps = MapCache(Path(a.data), channels=list(CHANNELS))
    pool = SegmentPool("train", a.data, seed=0, maps=maps)
    idx = np.random.default_rng(123).permutation(len(pool.index))[:a.segments]    # pool.fixed's draw
    picks = [pool.get(int(j)) for j in idx]
    turns = np.array([pool.ego_turns(int(j)) for j in idx])
    res = {"data": a.data, "segments": len(picks), "turning": int(turns.sum()), "every_nth_frame": EVERY, "frames": T}
    for plane in PLANES:
        mean, peak = measure(pool, picks, plane)
        res[plane] = {"mean_term": float(mean.mean()), "share_reaching_0.5": float((peak >= 0.5).mean()),
                      "turning_mean_term": float(mean[turns].mean()), "turning_share_reaching_0.5": float((peak[turns] >= 0.5).mean()),
                      "straight_mean_term": float(mean[~turns].mean())}
        print(plane, {k: round(v, 4) for k, v in res[plane].items()}, flush=True)
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
