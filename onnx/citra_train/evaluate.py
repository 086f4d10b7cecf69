"""Closed-loop validation in the style of the paper's Table 1 (4 s, only the
initial state observed, classmates forcing, 6 prior samples per segment,
"last timestep" conditions: waypoint = the recorded ego position at 4 s,
target speed = its speed there).

Metrics per condition set (-, W, TS, W/TS): ADE, minADE, FDE, minFDE (over
the 6 samples), miss rate (a sample ever > 2 m from the recording), MFD
(largest distance between two samples' final positions), collision and
off-road rates (approximate, read from the rendered birdviews: ego pixels
overlapping other agents' pixels > 2, or ego pixels off the drivable area > 4),
waypoint reach rate (a sample came within 2 m of the 4 s position) and target
speed reach rate (a sample's speed came within 1 m/s of the 4 s speed).
"""
from __future__ import annotations

import time

import numpy as np
import torch

from .conditions import last_timestep_conditions
from .data import SceneBatch
from .rollout import displacement, rollout

COND_SETS = {"-": (False, False), "W": (True, False), "TS": (False, True), "W/TS": (True, True)}


def evaluate(core, pool, maps, n_segments=120, samples=6, T=40, chunk=48, seed=0, log=print, cond_sets=None):
    core.eval()
    segs = pool.fixed(n_segments, seed=99)
    # the last-timestep conditions refer to frame T-1 of the evaluated window
    segs = [_crop(s, T) for s in segs]
    g = torch.Generator().manual_seed(seed)
    results = {}
    for name, (w, ts) in (cond_sets or COND_SETS).items():
        t0 = time.time()
        preds, gts, coll, off = [], [], [], []
        jobs = [s for s in segs for _ in range(samples)]
        for i in range(0, len(jobs), chunk):
            part = jobs[i:i + chunk]
            b = SceneBatch(part, maps, T=T)
            conds = [last_timestep_conditions(s, w, ts) for s in part]
            r = rollout(core, b, conds, "prior", T=T, gen=g, record_bv_stats=True)
            preds.append(r["pred"]); gts.append(r["gt"]); coll.append(r["collide"]); off.append(r["offroad"])
        pred = np.concatenate(preds).reshape(len(segs), samples, T, 4)
        gt = np.concatenate(gts).reshape(len(segs), samples, T, 4)[:, 0]
        coll = np.concatenate(coll).reshape(len(segs), samples)
        off = np.concatenate(off).reshape(len(segs), samples)
        err = np.linalg.norm(pred[..., :2] - gt[:, None, :, :2], axis=-1)     # [S, K, T]
        ade = err[..., 1:].mean(-1)
        fde = err[..., -1]
        fin = pred[:, :, -1, :2]
        mfd = np.max(np.linalg.norm(fin[:, :, None] - fin[:, None], axis=-1), axis=(1, 2))
        wp_reach = (np.linalg.norm(pred[..., :2] - gt[:, None, -1:, :2], axis=-1) <= 2.0).any(-1)
        ts_reach = (np.abs(pred[..., 3] - gt[:, None, -1:, 3]) <= 1.0).any(-1)
        res = {"ADE": ade.mean(), "minADE": ade.min(1).mean(), "FDE": fde.mean(), "minFDE": fde.min(1).mean(),
               "miss_rate": (err.max(-1) > 2.0).mean(), "MFD": mfd.mean(), "collision_rate": coll.mean(),
               "offroad_rate": off.mean(), "waypoint_reach_rate": wp_reach.mean(), "target_speed_reach_rate": ts_reach.mean()}
        res = {k: float(v) for k, v in res.items()}
        results[name] = res
        log(f"[eval] cond {name:5s} " + " ".join(f"{k} {v:.3f}" for k, v in res.items()) + f" ({time.time() - t0:.0f} s)")
    results["_setup"] = {"segments": len(segs), "samples": samples, "seconds": T / 10, "split": pool.split}
    core.train()
    return results


def _crop(seg, T):
    import copy
    s = copy.copy(seg)
    s.states = seg.states[:, :T]
    s.mask = seg.mask[:, :T]
    s.light_states = seg.light_states[:T]
    s.frames = seg.frames[:T]
    return s
