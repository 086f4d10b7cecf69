#!/usr/bin/env python3
"""Training throughput: segment rollouts per second for a fixed configuration.

    onnx/.venv-train/bin/python onnx/scripts/train_bench.py                       # the default recipe
    onnx/.venv-train/bin/python onnx/scripts/train_bench.py --batch 16 --conv1 nchw   # the recipe before the speed work
    onnx/.venv-train/bin/python onnx/scripts/train_bench.py --recipe-of onnx/runs/ab7-t80/ckpt.pt \
        --data onnx/datasets/v1-8s                                                    # what a run trains now

One optimiser step = `--batch` closed-loop posterior rollouts of the data
set's segments (40 frames in v1/v2, 80 in v1-8s: render through libcitra,
model, kinematics, backward, Adam), exactly what train.py does; the losses
are the defaults' (no auxiliary losses) unless `--recipe-of` takes a run's
(its loss settings, batch, weights, birdview planes and map option; not its
sampling weights or bf16). Prints wall time and process CPU time per step, so figures
mean something on a shared machine. Needs onnx/datasets/v2 (or --data).
"""
import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=6, help="timed optimiser steps (after 2 warm-up steps)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--bf16", type=int, choices=[0, 1], default=0)
    ap.add_argument("--conv1", choices=["channels_last", "nchw"], default="channels_last")
    ap.add_argument("--compile", type=int, choices=[0, 1], default=0, help="torch.compile the model step")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--data", default=None)
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--recipe-of", default=None, help="a run's ckpt.pt: train with its loss settings, batch and weights")
    a = ap.parse_args()
    import numpy as np
    import torch
    from citra_train.conditions import ConditionConfig
    from citra_train.data import SegmentPool
    from citra_train.model import Core, ModelConfig
    from citra_train.render import CHANNELS, MapCache
    from citra_train.rollout import LossConfig
    from citra_train.train import Trainer, build_core, loss_config
    from citra_data.loader import DEFAULT_ROOT
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    Core.fast_conv1 = a.conv1 == "channels_last"
    lcfg, batch, recipe, mcfg = LossConfig(), a.batch, {}, ModelConfig()
    if a.recipe_of:
        ck = torch.load(a.recipe_of, weights_only=False, map_location="cpu")
        recipe, mcfg = ck["recipe"], ModelConfig.from_dict(ck["model_cfg"])
        lcfg, batch = loss_config(recipe), recipe["batch"]
    core, opt = build_core(mcfg, a.device)
    if a.recipe_of:
        core.load_state_dict(ck["model"])
    # the run's planes and map option (sampling weights and bf16 are not taken over)
    maps = MapCache(Path(a.data) if a.data else DEFAULT_ROOT, junctions_from_lanes=bool(recipe.get("junctions_from_lanes")),
                    channels=mcfg.channels(CHANNELS))
    pool = SegmentPool("train", a.data, max_shards=40, seed=0, maps=maps, log=lambda m: None)
    a.batch = batch
    if a.compile:
        core.step = torch.compile(core.step, dynamic=False)
    tr = Trainer(core, opt, pool, maps, ConditionConfig(), lcfg, batch, a.device, bool(a.bf16))
    rng = np.random.default_rng(0)
    t_warm = time.perf_counter()
    for _ in range(2):
        tr.step(rng, 1e-4, 1.0)
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(a.steps):
        tr.step(rng, 1e-4, 1.0)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    n = a.steps * a.batch
    res = {"warmup_s": w0 - t_warm, "compile": a.compile, "batch": a.batch, "threads": a.threads, "bf16": a.bf16, "conv1": a.conv1, "device": a.device,
           "steps": a.steps, "seg_per_s": n / wall, "seg_per_cpu_s": n / cpu,
           "ms_per_step_wall": wall * 1e3 / a.steps, "ms_per_step_cpu": cpu * 1e3 / a.steps}
    if a.json:
        print(json.dumps(res))
    else:
        print(f"batch {a.batch} threads {a.threads} bf16 {a.bf16} conv1 {a.conv1} {a.device}: "
              f"{res['seg_per_s']:.1f} segments/s wall, {res['seg_per_cpu_s']:.1f} per CPU-second "
              f"({res['ms_per_step_wall']:.0f} ms wall, {res['ms_per_step_cpu']:.0f} ms CPU per step; compile {a.compile}, "
              f"warm-up {res['warmup_s']:.0f} s)")


if __name__ == "__main__":
    main()
