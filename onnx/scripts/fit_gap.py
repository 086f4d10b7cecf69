#!/usr/bin/env python3
"""Does the model fit its training segments better than unseen ones? (over-fitting check)

    CITRA_LIB=... onnx/.venv-train/bin/python onnx/scripts/fit_gap.py --checkpoint onnx/runs/LINE/ckpt.pt \
        --data onnx/datasets/v1-8s --segments 240 [--weights ema|raw] [--out FILE.json]

The training loop's own validation (train.py validate(): posterior -ELBO per step over 4 s with sampled
conditions, and a 4 s prior rollout's ADE / off-road / collision, no condition) on the same number of
segments drawn uniformly from the train split (their first 4 s) and from the val split. Same code, same
seeds, so the two columns differ only in whether the model has trained on the segments. A large gap
says more data (not more steps) is the lever.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from citra_train.conditions import ConditionConfig, make_conditions  # noqa: E402
from citra_train.data import SceneBatch, SegmentPool  # noqa: E402
from citra_train.model import Core, ModelConfig  # noqa: E402
from citra_train.render import CHANNELS, MapCache  # noqa: E402
from citra_train.rollout import displacement, rollout  # noqa: E402
from citra_train.train import loss_config  # noqa: E402


def measure(core, segs, maps, ccfg, lcfg, chunk=48):
    out = {k: [] for k in ("elbo", "nll_pos", "prior_ade", "prior_offroad", "prior_collision")}
    for i in range(0, len(segs), chunk):
        part = segs[i:i + chunk]
        rng = np.random.default_rng(7)
        conds = [make_conditions(s, ccfg, rng) for s in part]
        with torch.no_grad():
            r = rollout(core, SceneBatch(part, maps, T=40), conds, "posterior", T=40, loss_cfg=lcfg)
            none = [make_conditions(s, ConditionConfig(strategy="none"), rng) for s in part]
            rp = rollout(core, SceneBatch(part, maps, T=40), none, "prior", T=40, gen=torch.Generator().manual_seed(7),
                       record_bv_stats=True)
        w = len(part)
        out["elbo"].append((float(r["nll_pos"] + r["nll_heading"] + r["nll_speed"] + r["kl"]), w))
        out["nll_pos"].append((float(r["nll_pos"]), w))
        err = displacement(rp["pred"], rp["gt"])
        out["prior_ade"].append((float(err[:, 1:].mean()), w))
        out["prior_offroad"].append((float(np.asarray(rp["offroad"], dtype=float).mean()), w))
        out["prior_collision"].append((float(np.asarray(rp["collide"], dtype=float).mean()), w))
    return {k: sum(v * w for v, w in xs) / sum(w for _, w in xs) for k, xs in out.items()}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--segments", type=int, default=240)
    p.add_argument("--weights", choices=["ema", "raw"], default="ema")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    torch.set_num_threads(1)
    ck = torch.load(a.checkpoint, weights_only=False, map_location="cpu")
    mcfg = ModelConfig.from_dict(ck["model_cfg"])
    core = Core(mcfg)
    core.load_state_dict(ck["ema"] if a.weights == "ema" and "ema" in ck else ck["model"])
    core.eval()
    recipe = ck["recipe"]
    maps = MapCache(Path(a.data), junctions_from_lanes=bool(recipe.get("junctions_from_lanes")),
                    channels=mcfg.channels(CHANNELS))
    lcfg = loss_config(recipe)
    # the run's own condition sampling, as train.py builds it
    ccfg = ConditionConfig(strategy="sampled", waypoint_jitter=float(recipe.get("waypoint_jitter") or 0.0),
                           p_ts_cruise=float(recipe.get("ts_cruise") or 0.0),
                           ts_cruise_over=recipe.get("ts_cruise_over") or "track")
    res = {"checkpoint": a.checkpoint, "step": ck["state"]["step"], "weights": a.weights, "segments": a.segments}
    for split in ("train", "val"):
        pool = SegmentPool(split, a.data, seed=0, maps=maps)
        res[split] = measure(core, pool.fixed(a.segments), maps, ccfg, lcfg)
        print(split, {k: round(v, 3) for k, v in res[split].items()}, flush=True)
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
