"""Training loop: ELBO with closed-loop ego rollouts, classmates forcing and
Control-ITRA conditions. Entry point: onnx/scripts/train.py (see --help).

Training accumulates: the budget is a number of optimiser steps (`--steps`),
the learning-rate and KL schedules are functions of the step, and every
invocation (`--minutes` of wall clock at most) resumes from
onnx/runs/<variant>/ckpt.pt (model, optimiser, RNG states) and appends a
"phase" (steps, machine, device, commit, arguments) to the run's history.
The run directory is committed, so the next session, on any machine,
continues exactly where this one stopped.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import signal
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from .conditions import ConditionConfig, make_conditions
from .data import SceneBatch, SegmentPool, dataset_version
from .model import Core, ModelConfig, count_params, macs_per_agent
from .render import CHANNELS, ROOT, MapCache
from .rollout import LossConfig, displacement, perturb_start, rollout

VARIANTS = {
    "itra": ("none", "itra.onnx"),
    "control-itra-last-timestep": ("last", "control_itra_last_timestep.onnx"),
    "control-itra": ("sampled", "control_itra.onnx"),
}
RUNS = ROOT / "onnx" / "runs"
# --oncoming-lanes N: which plane of the lanes running against the ego
ONCOMING_PLANES = {1: "oncoming_lanes", 2: "oncoming_lanes_net"}
# Arguments that define the optimisation; a resumed run keeps the checkpoint's
# values unless they are given again on the command line (then a new phase
# records the change).
RECIPE_ARGS = ("batch", "lr", "steps", "kl_warmup", "detach_every", "p_perturb", "free_bits", "p_prior",
               "posterior_inputs", "lookahead", "sigma_pos", "bf16", "perturb_lateral", "offroad_weight", "waypoint_jitter",
               "collision_weight", "redlight_weight", "oncoming_weight", "standing_weight", "red_approach_weight", "queue_approach_weight",
               "junctions_from_lanes", "ema_decay", "lane_centres", "oncoming_lanes", "lr_floor", "ts_cruise", "ts_cruise_over",
               "turn_weight", "sigma_heading", "supplement_share", "ts_dt_max", "rest_weight",
               "unexplained_stop_weight", "yield_lines", "yield_lines_init", "aux_warmup", "snapshot_every")


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--variant", choices=list(VARIANTS), default="control-itra")
    p.add_argument("--steps", type=int, default=None, help="total optimiser-step budget of the run (schedules use it)")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock limit of THIS invocation (then checkpoint and stop)")
    p.add_argument("--pause-at", type=int, default=None,
                   help="stop THIS invocation at this step (checkpoint, resumable) without changing the budget or its schedules")
    p.add_argument("--quick", action="store_true", help="about a minute on a tiny subset, end to end incl. export")
    p.add_argument("--fresh", action="store_true", help="start over even if the run directory holds a checkpoint")
    p.add_argument("--run-dir", default=None, help="default onnx/runs/<variant> (onnx/runs/quick/<variant> with --quick)")
    p.add_argument("--data", default=None, help="dataset root (default onnx/datasets/v2)")
    p.add_argument("--batch", type=int, default=None, help="segments per optimiser step (default 32)")
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default 1e-3)")
    p.add_argument("--lr-floor", type=float, default=None,
                   help="where the cosine ends, as a fraction of the peak learning rate (default 0.1)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu", help="torch device for the network (rendering stays on the CPU)")
    p.add_argument("--bf16", type=int, choices=[0, 1], default=None, help="bf16 autocast for convs and matmuls (CPU AMX / GPU)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=25)
    p.add_argument("--ckpt-minutes", type=float, default=5.0)
    p.add_argument("--val-every", type=int, default=500, help="validate every N steps")
    p.add_argument("--val-segments", type=int, default=48)
    p.add_argument("--kl-warmup", type=float, default=None, help="fraction of the step budget over which beta goes 0 -> 1")
    p.add_argument("--aux-warmup", type=float, default=None,
                   help="fraction of the step budget over which the off-road, collision and oncoming weights rise "
                        "geometrically from 1/1000 of their value to all of it (0: full weight from step 0)")
    p.add_argument("--snapshot-every", type=int, default=None,
                   help="every N steps also keep the weights (the average when there is one) in "
                        "RUN/snapshots/step_N.pt, exportable like ckpt.pt: later arms are gated against the run at "
                        "equal steps, and the gate's learning curve is read from them")
    p.add_argument("--export", default=None, help="ONNX path written when the step budget is reached")
    p.add_argument("--no-export", action="store_true")
    p.add_argument("--detach-every", type=int, default=None, help="truncated BPTT window through the kinematics (steps; 0 = full)")
    p.add_argument("--p-perturb", type=float, default=None)
    p.add_argument("--free-bits", type=float, default=None)
    p.add_argument("--p-prior", type=float, default=None)
    p.add_argument("--posterior-inputs", choices=["lookahead", "full"], default=None)
    p.add_argument("--lookahead", type=int, default=None)
    p.add_argument("--sigma-pos", type=float, default=None)
    p.add_argument("--perturb-lateral", type=float, default=None, help="std (m) of the start's lateral perturbation")
    p.add_argument("--offroad-weight", type=float, default=None, help="weight of the auxiliary off-road loss (0: off)")
    p.add_argument("--collision-weight", type=float, default=None, help="weight of the auxiliary collision loss (0: off)")
    p.add_argument("--redlight-weight", type=float, default=None, help="weight of the auxiliary red-light loss (0: off)")
    p.add_argument("--oncoming-weight", type=float, default=None,
                   help="weight of the auxiliary wrong-side loss (the next box's corners on the model's oncoming-lanes plane; "
                        "needs --oncoming-lanes 1 or 2; 0: off)")
    p.add_argument("--rest-weight", type=float, default=None,
                   help="weight of the auxiliary overshoot loss (the predicted centre's progress past where the recorded "
                        "ego comes to rest, squared; 0: off)")
    p.add_argument("--standing-weight", type=float, default=None,
                   help="relative sampling weight of segments whose ego stands still throughout (1: uniform)")
    p.add_argument("--junctions-from-lanes", type=int, choices=[0, 1], default=None,
                   help="SUMO nets: draw junctions by their internal lanes, not their polygons (1), as Lanelet2 and "
                        "OpenDRIVE maps do; the exported spec records it and the evaluation renders alike")
    p.add_argument("--lane-centres", type=int, choices=[0, 1], default=None,
                   help="add the lane_centres birdview plane (every lane's centre line, junction connectors included); "
                        "a checkpoint trained without it, resumed with it, gets conv1 widened by a zero-weight input plane")
    p.add_argument("--yield-lines", type=int, choices=[0, 1], default=None,
                   help="add the yield_lines birdview plane (give-way lines where a lane enters a junction without the "
                        "right of way: SUMO nets' minor links); widens a checkpoint trained without it as --lane-centres does")
    p.add_argument("--yield-lines-init", type=float, default=None,
                   help="when --yield-lines widens conv1: start the plane's weights at light_red's times this "
                        "(0, the default: zero weights)")
    p.add_argument("--oncoming-lanes", type=int, choices=[0, 1, 2], default=None,
                   help="add the oncoming_lanes birdview plane (the area of every lane running against the ego; 1: "
                        "where lanes overlap the last drawn shows, 2: their net direction, oncoming_lanes_net); "
                        "widens a checkpoint trained without it as --lane-centres does; a run on 1 resumed with 2 "
                        "swaps the plane in place (conv1's weights for it kept: the planes agree off junctions)")
    p.add_argument("--red-approach-weight", type=float, default=None,
                   help="relative sampling weight of segments whose ego drives toward a red light (1: uniform)")
    p.add_argument("--queue-approach-weight", type=float, default=None,
                   help="relative sampling weight of segments whose ego drives toward a standing car ahead (1: uniform)")
    p.add_argument("--unexplained-stop-weight", type=float, default=None,
                   help="relative sampling weight of segments whose ego comes to rest with no red light or car ahead "
                        "(it yields; 1: uniform)")
    p.add_argument("--turn-weight", type=float, default=None,
                   help="relative sampling weight of segments whose ego turns by more than 0.5 rad (1: uniform)")
    p.add_argument("--supplement", default=None,
                   help="a second build mixed into the training split (e.g. the stopped-car one, make_dataset.py --stops)")
    p.add_argument("--supplement-share", type=float, default=None,
                   help="share of every training batch drawn from --supplement (recipe: a resumed run keeps it)")
    p.add_argument("--sigma-heading", type=float, default=None,
                   help="heading sigma (rad) of the imitation loss (default 0.1; smaller weighs heading errors more)")
    p.add_argument("--waypoint-jitter", type=float, default=None, help="lateral std (m) of training waypoints (0: off)")
    p.add_argument("--ts-dt-max", type=int, default=None,
                   help="Algorithm 3's longest time between sampled target speeds, in steps (default 40 = 4 s; "
                        "the shortest stays 10 = 1 s)")
    p.add_argument("--ts-cruise", type=float, default=None,
                   help="share of target-speed segments given one cruise target (the ego's top speed over its track) "
                        "instead of Algorithm 3's sampled future speeds (0: off)")
    p.add_argument("--ts-cruise-over", choices=["track", "segment", "slowing", "explained"], default=None,
                   help="the cruise target is the top speed over the segment's frames or over the whole recorded track; "
                        "slowing: over the segment, and only where the recording slows after it; explained: as slowing, "
                        "and only where the slowing has a visible cause (red/yellow stop line, slower car ahead, turn) "
                        "(a run that does not say: track)")
    p.add_argument("--ema-decay", type=float, default=None,
                   help="keep an exponential moving average of the weights with this decay per step (0: off); "
                        "saved in the checkpoint as 'ema', exported with export.py --weights ema")
    p.add_argument("--eval-segments", type=int, default=120, help="val segments for the final closed-loop evaluation (0: skip)")
    return p.parse_args(argv)


DEFAULTS = {"batch": 32, "lr": 1e-3, "steps": 20000, "kl_warmup": 0.1, "bf16": 0, "lr_floor": 0.1}


def lr_at(frac, base, floor=0.1):
    """Linear warm-up over 2% of the budget, then a cosine from `base` down to `floor * base`.
    A run resumed with a lower floor late in its budget drops its rate at once (a step decay)."""
    warm = 0.02
    if frac < warm:
        return base * max(frac / warm, 0.05)
    return base * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, (frac - warm) / (1 - warm)))))


AUX_WARMUP_START = 1e-3  # share of the auxiliary weights at step 0 under --aux-warmup


def aux_scale_at(frac, warmup):
    """Share of the off-road, collision and oncoming weights at `frac` of the budget.
    The shipped line raised those weights by hand, x10 at a time over ~16000 steps, after
    learning to imitate first (off-road 10 at step 8000 ... 10000 at 28700); a run from
    scratch gets the same shape from one schedule: 1/1000 of each weight at step 0,
    rising geometrically to all of it at `warmup` of the budget."""
    if not warmup or frac >= warmup:
        return 1.0
    return AUX_WARMUP_START ** (1.0 - max(frac, 0.0) / warmup)


def manifest_hash(data_root=None) -> str:
    from citra_data.loader import manifest_content_hash
    return manifest_content_hash(data_root)


def loss_config(recipe) -> LossConfig:
    lc = LossConfig()
    for k in ("detach_every", "p_perturb", "free_bits", "p_prior", "posterior_inputs", "lookahead", "sigma_pos",
              "perturb_lateral", "offroad_weight", "collision_weight", "redlight_weight", "oncoming_weight",
              "sigma_heading", "rest_weight"):
        if recipe.get(k) is not None:
            setattr(lc, k, recipe[k])
    return lc


def condition_config(recipe, strategy) -> ConditionConfig:
    """The training conditions of a recipe; unset settings keep ConditionConfig's defaults."""
    cfg = ConditionConfig(strategy=strategy, waypoint_jitter=float(recipe.get("waypoint_jitter") or 0.0),
                          p_ts_cruise=float(recipe.get("ts_cruise") or 0.0),
                          ts_cruise_over=recipe.get("ts_cruise_over") or "track")
    if recipe.get("ts_dt_max") is not None:
        cfg.dt_max = int(recipe["ts_dt_max"])
    return cfg


class Trainer:
    """One optimiser step = one batch of closed-loop posterior rollouts."""

    def __init__(self, core, opt, pool, maps, ccfg, lcfg, batch, device="cpu", bf16=False, ema=None):
        self.core, self.opt, self.pool, self.maps = core, opt, pool, maps
        self.ccfg, self.lcfg, self.batch = ccfg, lcfg, batch
        self.device, self.bf16 = torch.device(device), bf16
        self.ema = ema

    def autocast(self):
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def step(self, rng, lr, beta, aux_scale=1.0) -> dict:
        for gp in self.opt.param_groups:
            gp["lr"] = lr
        segs = self.pool.sample(rng, self.batch)
        batch = SceneBatch(segs, self.maps)
        conds = [make_conditions(s, self.ccfg, rng) for s in segs]
        start = perturb_start(batch.ego_gt()[:, 0], rng, self.lcfg)
        prior_rows = rng.random(len(segs)) < self.lcfg.p_prior
        with self.autocast():
            r = rollout(self.core, batch, conds, "posterior", start=start, loss_cfg=self.lcfg, prior_mask=prior_rows,
                        device=self.device)
        nll = r["nll_pos"] + r["nll_heading"] + r["nll_speed"]
        aux = (self.lcfg.offroad_weight * r["offroad"] + self.lcfg.collision_weight * r["collision"]
               + self.lcfg.oncoming_weight * r["oncoming"])
        loss = (nll + beta * r["kl_fb"] + aux_scale * aux + self.lcfg.redlight_weight * r["redlight"]
                + self.lcfg.rest_weight * r["overshoot"])
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        gn = torch.nn.utils.clip_grad_norm_(self.core.parameters(), 5.0)
        if torch.isfinite(loss):
            self.opt.step()
            if self.ema is not None:
                self.ema.update(self.core)
        rec = {k: float(v.detach()) for k, v in (("loss", loss), ("nll_pos", r["nll_pos"]), ("nll_heading", r["nll_heading"]),
                                                  ("nll_speed", r["nll_speed"]), ("kl", r["kl"]), ("gnorm", gn),
                                                  ("offroad", r["offroad"]), ("collision", r["collision"]),
                                                  ("redlight", r["redlight"]), ("oncoming", r["oncoming"]),
                                                  ("overshoot", r["overshoot"]))}
        rec["ade_post"] = float(displacement(r["pred"], r["gt"])[:, 1:].mean())
        rec["segments"] = len(segs)
        return rec


class WeightAverage:
    """Exponential moving average of a model's weights (Polyak averaging):
    after every optimiser step avg = decay * avg + (1 - decay) * weights.
    Checkpoints of one run differ by more than the A/B effects measured
    (the model card's "How much to trust these A/Bs"); the average over the
    last ~1 / (1 - decay) steps is the candidate that noise hurts less.
    Buffers (none in Core today) are copied, not averaged."""

    def __init__(self, core, decay, state=None):
        self.decay = float(decay)
        self.avg = {k: v.detach().clone() for k, v in core.state_dict().items()}
        if state is not None:
            for k, v in state.items():
                self.avg[k].copy_(v)

    @torch.no_grad()
    def update(self, core):
        for k, v in core.state_dict().items():
            a = self.avg[k]
            if a.dtype.is_floating_point:
                a.mul_(self.decay).add_(v.detach(), alpha=1.0 - self.decay)
            else:
                a.copy_(v)

    def state_dict(self):
        return self.avg


def widen_input(core, opt, mcfg, names, device, ck, init=None):
    """A copy of `core` whose conv1 takes the planes `names` after its own,
    with zero weights on them (so it computes what `core` does, up to float
    rounding: a warm start for a new birdview plane) or, for a plane named
    in `init` ({name: (source plane name, scale)}), the source plane's
    weights times scale (the model reads the new plane as it reads the
    source: a give-way line as half a red light), and a copy of its Adam
    with conv1.weight's state widened: first moments 0, second moments the
    mean of the existing planes' (zeros there would give the new weights
    several times the learning rate for hundreds of steps, as Adam's bias
    correction is long spent). The checkpoint's weight average (ck["ema"],
    when there) is widened with zeros too. `core` and `opt` are left as
    they were."""
    import copy
    import dataclasses
    new_cfg = dataclasses.replace(mcfg, extra_channels=tuple(mcfg.extra_channels) + tuple(names),
                                  in_channels=mcfg.in_channels + len(names))
    n = len(names)
    zeros = lambda w: torch.zeros(w.shape[0], n, *w.shape[2:], dtype=w.dtype, device=w.device)
    names_before = mcfg.channels(CHANNELS)

    def widened(w):
        extra = zeros(w)
        for j, name in enumerate(names):
            if name in (init or {}):
                source, scale = init[name]
                extra[:, j] = w[:, names_before.index(source)] * scale
        return torch.cat([w, extra], 1)

    sd = core.state_dict()
    sd["conv1.weight"] = widened(sd["conv1.weight"])
    new_core, new_opt = build_core(new_cfg, device)
    new_core.load_state_dict(sd)
    osd = copy.deepcopy(opt.state_dict())
    k = [name for name, _ in core.named_parameters()].index("conv1.weight")
    slot_state = osd["state"].get(osd["param_groups"][0]["params"][k], {})
    shape = core.conv1.weight.shape
    for key, t in list(slot_state.items()):
        if torch.is_tensor(t) and t.shape == shape:           # exp_avg, exp_avg_sq (max_exp_avg_sq with amsgrad)
            fill = t.mean(1, keepdim=True).expand(-1, n, -1, -1) if key != "exp_avg" else zeros(t)
            slot_state[key] = torch.cat([t, fill], 1)
    new_opt.load_state_dict(osd)
    if ck.get("ema") is not None:
        ck["ema"] = dict(ck["ema"], **{"conv1.weight": widened(ck["ema"]["conv1.weight"])})
    return new_core, new_opt, new_cfg


def build_core(mcfg, device):
    core = Core(mcfg).to(device)
    return core, torch.optim.Adam(core.parameters(), lr=1e-3)


def main(argv=None):
    args = parse(argv)
    torch.set_num_threads(args.threads)
    cond_strategy, onnx_name = VARIANTS[args.variant]
    run_dir = Path(args.run_dir or (RUNS / ("quick" if args.quick else "") / args.variant))
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt = run_dir / "ckpt.pt"
    log_f = open(run_dir / "train.log", "a")

    def log(msg):
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {msg}"
        print(line, flush=True)
        log_f.write(line + "\n")
        log_f.flush()

    given = {k: getattr(args, k) for k in RECIPE_ARGS}
    if args.quick:
        given.update(steps=given["steps"] or 12, batch=min(given["batch"] or 8, 8))
        args.val_segments = min(args.val_segments, 8)
        args.eval_segments = min(args.eval_segments, 8)
        args.log_every, args.val_every = 4, 1000000
    device = torch.device(args.device)
    mcfg = ModelConfig()
    resumed = ckpt.exists() and not args.fresh
    if resumed:
        ck = torch.load(ckpt, weights_only=False, map_location="cpu")
        if ck.get("variant") != args.variant:
            raise SystemExit(f"{ckpt} holds variant {ck.get('variant')!r}, not {args.variant!r} (use --run-dir or --fresh)")
        recipe = dict(ck["recipe"])
        recipe.update({k: v for k, v in given.items() if v is not None})
        mcfg = ModelConfig.from_dict(ck["model_cfg"])
    else:
        recipe = {k: (v if v is not None else DEFAULTS.get(k)) for k, v in given.items()}
    recipe["bf16"] = int(recipe.get("bf16") or 0)
    # the extra planes a run starts with, in this order (a run adds planes after them, never drops them)
    want_extra = tuple(name for name in ("lane_centres", "oncoming_lanes", "yield_lines") if recipe.get(name))
    want_extra = tuple(ONCOMING_PLANES[int(recipe["oncoming_lanes"])] if name == "oncoming_lanes" else name for name in want_extra)
    if resumed and "oncoming_lanes" in mcfg.extra_channels and "oncoming_lanes_net" in want_extra:
        # the net plane replaces the last-drawn one in place: same input of conv1, same weights
        mcfg.extra_channels = tuple("oncoming_lanes_net" if c == "oncoming_lanes" else c for c in mcfg.extra_channels)
        log("[model] the oncoming_lanes plane is now oncoming_lanes_net (conv1's weights for it kept)")
    widen = ()
    if resumed:
        have = tuple(mcfg.extra_channels)
        if any(c not in want_extra for c in have):
            raise SystemExit(f"{ckpt} sees planes {have} beyond the standard ones, the run asks for {want_extra}; "
                             f"a run can add planes, not drop them")
        # a plane added to a run comes after those it has, whatever the order above: conv1's inputs keep their places
        widen = tuple(c for c in want_extra if c not in have)
    else:
        mcfg.extra_channels = want_extra
        mcfg.in_channels = len(CHANNELS) + len(want_extra)
    torch.manual_seed(args.seed)
    core, opt = build_core(mcfg, device)
    state = {"step": 0, "elapsed": 0.0, "segments": 0, "history": [], "val": [], "phases": []}
    rng = np.random.default_rng(args.seed)
    if resumed:
        core.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        if widen:
            scale = float(recipe.get("yield_lines_init") or 0.0)
            init = {"yield_lines": ("light_red", scale)} if scale else None
            core, opt, mcfg = widen_input(core, opt, mcfg, widen, device, ck, init=init)
            how = (f"yield_lines from light_red's weights x{scale}, the rest zero" if init
                   else "zero weights: the model computes what it did")
            log(f"[model] conv1 widened by the planes {list(widen)} ({how})")
        state = ck["state"]
        state.setdefault("phases", [])
        rng = np.random.default_rng()
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        log(f"[resume] {ckpt}: step {state['step']} of {recipe['steps']}, {state['segments']} segments, "
            f"{state['elapsed'] / 60:.1f} min of training so far")
    from .export import source_commit
    phase = {"start_step": state["step"], "end_step": state["step"], "started": time.strftime("%Y-%m-%d %H:%M:%S"),
             "machine": f"{platform.node()} {platform.processor() or platform.machine()} {os.cpu_count()} cpus",
             "device": str(device) if device.type != "cuda" else f"cuda {torch.cuda.get_device_name(device)}",
             "threads": args.threads, "commit": source_commit(), "recipe": dict(recipe), "seconds": 0.0}
    state["phases"].append(phase)

    maps = MapCache(Path(args.data) if args.data else Path(__import__("citra_data.loader", fromlist=["x"]).DEFAULT_ROOT),
                    junctions_from_lanes=bool(recipe.get("junctions_from_lanes")), channels=mcfg.channels(CHANNELS))
    t_load = time.time()
    train = SegmentPool("train", args.data, max_shards=3 if args.quick else None, seed=args.seed, maps=maps, log=log)
    val = SegmentPool("val", args.data, max_shards=2 if args.quick else None, seed=args.seed, maps=maps, log=log)
    data_version = dataset_version(args.data)
    data_hash = manifest_hash(args.data)
    sup_share = float(recipe.get("supplement_share") or 0.0)
    if sup_share > 0:
        if not args.supplement:
            raise SystemExit(f"the recipe mixes in a supplement (share {sup_share}): give --supplement DIR")
        n_sup = train.add_supplement(args.supplement, sup_share, log=log)
        phase["supplement"] = {"version": dataset_version(args.supplement),
                               "manifest_sha256_16": manifest_hash(args.supplement), "train_segments": n_sup,
                               "share": sup_share}
        log(f"[data] supplement {phase['supplement']['version']} ({phase['supplement']['manifest_sha256_16']}): "
            f"{n_sup} train segments, {sup_share:.0%} of every batch")
    elif args.supplement:
        raise SystemExit("--supplement needs --supplement-share (the share of every batch drawn from it)")
    if resumed and ck.get("data_hash") not in (None, data_hash):
        log(f"[data] WARNING: the dataset manifest changed ({ck.get('data_hash')} -> {data_hash}); recorded in the phase")
    phase["data"] = {"version": data_version, "manifest_sha256_16": data_hash, "train_segments": len(train)}
    log(f"[data] {data_version} ({data_hash}): train {len(train)} segments / {len(train.locations())} locations, "
        f"val {len(val)} segments ({time.time() - t_load:.1f} s)")

    sw = float(recipe.get("standing_weight") or 1.0)
    rw = float(recipe.get("red_approach_weight") or 1.0)
    qw = float(recipe.get("queue_approach_weight") or 1.0)
    tw = float(recipe.get("turn_weight") or 1.0)
    uw = float(recipe.get("unexplained_stop_weight") or 1.0)
    if sw != 1.0 or rw != 1.0 or qw != 1.0 or tw != 1.0 or uw != 1.0:
        t_w = time.time()
        frac = train.set_sampling_weights(standing=sw, red_approach=rw, queue_approach=qw, turn=tw, unexplained_stop=uw)
        log(f"[data] sampling weights: standing egos x{sw}, egos driving toward a red light x{rw}, "
            f"toward a standing car x{qw}, turning x{tw}, stopping unexplained x{uw}; fractions of the training segments {frac} "
            f"({time.time() - t_w:.1f} s)")
    ccfg = condition_config(recipe, cond_strategy)
    lcfg = loss_config(recipe)
    ema = None
    if float(recipe.get("ema_decay") or 0.0) > 0:
        # a run that turns the average on later starts it from its current weights
        saved = ck.get("ema") if resumed else None
        ema = WeightAverage(core, recipe["ema_decay"], saved)
        if saved is None:
            state["ema_since"] = state["step"]
            log(f"[ema] weight average (decay {recipe['ema_decay']}) starts at step {state['step']} from the current weights")
    trainer = Trainer(core, opt, train, maps, ccfg, lcfg, recipe["batch"], device, bool(recipe["bf16"]), ema)
    log(f"[model] {args.variant}: {count_params(core)} exported parameters, {macs_per_agent(mcfg)['total'] / 1e6:.2f} M MACs/agent; "
        f"conditions {asdict(ccfg)}; loss {asdict(lcfg)}; recipe {recipe}; device {phase['device']}, threads {args.threads}")

    val_segs = val.fixed(args.val_segments)

    # What export.py needs of a checkpoint or a snapshot besides the weights.
    header = {"model_cfg": mcfg.to_dict(), "variant": args.variant, "recipe": recipe, "data_hash": data_hash,
              "data_version": data_version}

    def save():
        save_replacing(ckpt, lambda tmp: torch.save(
            {"model": core.state_dict(), "opt": opt.state_dict(), "state": state, "rng": rng.bit_generator.state,
             "torch_rng": torch.get_rng_state(), **header, **({"ema": ema.state_dict()} if ema else {})}, tmp))
        write_history(run_dir, args.variant, state, recipe)

    def save_snapshot():
        """The weights alone (~1.4 MB; no optimiser state, no history), exportable
        with export.py like a checkpoint; the average when the run keeps one."""
        weights = {"ema": ema.state_dict()} if ema else {"model": core.state_dict()}
        snap = run_dir / "snapshots" / f"step_{state['step']}.pt"
        snap.parent.mkdir(exist_ok=True)
        save_replacing(snap, lambda tmp: torch.save(
            {**header, "state": {k: v for k, v in state.items() if k not in ("history", "val")}, **weights}, tmp))

    def validate():
        core.eval()
        t0 = time.time()
        vb = SceneBatch(val_segs, maps, T=40)
        vrng = np.random.default_rng(7)
        conds = [make_conditions(s, ccfg, vrng) for s in val_segs]
        with torch.no_grad():
            r = rollout(core, vb, conds, "posterior", T=40, loss_cfg=lcfg, device=device)
        g = torch.Generator().manual_seed(7)
        none = [make_conditions(s, ConditionConfig(strategy="none"), vrng) for s in val_segs]
        vb2 = SceneBatch(val_segs, maps, T=40)
        rp = rollout(core, vb2, none, "prior", T=40, gen=g, device=device, record_bv_stats=True)
        err = displacement(rp["pred"], rp["gt"])
        core.train()
        v = {"step": state["step"], "segments": state["segments"], "elapsed": state["elapsed"],
             "nll_pos": float(r["nll_pos"]), "nll_heading": float(r["nll_heading"]), "nll_speed": float(r["nll_speed"]),
             "kl": float(r["kl"]), "elbo": float(r["nll_pos"] + r["nll_heading"] + r["nll_speed"] + r["kl"]),
             "prior_ade": float(err[:, 1:].mean()), "prior_fde": float(err[:, -1].mean()),
             "prior_offroad": float(rp["offroad"].mean()), "prior_collision": float(rp["collide"].mean()),
             "seconds": time.time() - t0}
        state["val"].append(v)
        log(f"[val] step {v['step']} -ELBO/step {v['elbo']:.3f} (pos {v['nll_pos']:.3f} head {v['nll_heading']:.3f} "
            f"speed {v['nll_speed']:.3f} kl {v['kl']:.3f}) prior 4 s ADE {v['prior_ade']:.2f} m FDE {v['prior_fde']:.2f} m "
            f"off-road {v['prior_offroad']:.3f} coll {v['prior_collision']:.3f} ({v['seconds']:.0f} s)")

    core.train()
    t_inv = time.time()
    t_cpu = time.process_time()
    elapsed0 = state["elapsed"]
    last_ckpt = time.time()
    if not state["val"]:
        validate()
    agg, t_log, segs_log, cpu_log = {}, time.time(), 0, time.process_time()
    limit = args.minutes * 60.0 if args.minutes else float("inf")
    steps = recipe["steps"]
    stop_at = min(steps, args.pause_at) if args.pause_at else steps
    with stop_on_signals(log) as stop:
        while state["step"] < stop_at and time.time() - t_inv < limit and not stop["requested"]:
            frac = state["step"] / steps
            beta = min(1.0, frac / recipe["kl_warmup"]) if recipe["kl_warmup"] > 0 else 1.0
            aux_scale = aux_scale_at(frac, recipe.get("aux_warmup"))
            rec = trainer.step(rng, lr_at(frac, recipe["lr"], recipe.get("lr_floor") or DEFAULTS["lr_floor"]), beta, aux_scale)
            state["step"] += 1
            state["segments"] += rec.pop("segments")
            segs_log += recipe["batch"]
            state["elapsed"] = elapsed0 + time.time() - t_inv
            for k, v in rec.items():
                agg.setdefault(k, []).append(v)
            if state["step"] % args.log_every == 0:
                dt, dcpu = time.time() - t_log, time.process_time() - cpu_log
                h = {k: round(float(np.mean(v)), 4) for k, v in agg.items()}
                h.update({"step": state["step"], "segments": state["segments"], "elapsed": round(state["elapsed"], 1),
                          "beta": round(beta, 3), "aux_scale": round(aux_scale, 5), "lr": opt.param_groups[0]["lr"], "seg_per_s": round(segs_log / dt, 2),
                          "seg_per_cpu_s": round(segs_log / max(dcpu, 1e-9), 2)})
                state["history"].append(h)
                log(f"step {h['step']:6d}/{steps} | loss {h['loss']:8.3f} pos {h['nll_pos']:7.3f} head {h['nll_heading']:6.3f} "
                    f"speed {h['nll_speed']:6.3f} kl {h['kl']:6.3f} off {h['offroad']:.4f} coll {h.get('collision', 0.0):.4f} red {h.get('redlight', 0.0):.4f} onc {h.get('oncoming', 0.0):.4f} over {h.get('overshoot', 0.0):.4f} beta {beta:.2f} | ADE(q) {h['ade_post']:.2f} m | "
                    f"gn {h['gnorm']:.1f} lr {h['lr']:.1e} | {h['seg_per_s']:.1f} seg/s ({h['seg_per_cpu_s']:.1f} per CPU-s)")
                agg, t_log, segs_log, cpu_log = {}, time.time(), 0, time.process_time()
            if state["step"] % args.val_every == 0:
                validate()
            if recipe.get("snapshot_every") and state["step"] % recipe["snapshot_every"] == 0:
                save_snapshot()
            if time.time() - last_ckpt > args.ckpt_minutes * 60:
                phase.update(end_step=state["step"], seconds=round(time.time() - t_inv, 1))
                save()
                last_ckpt = time.time()
    done = state["step"] >= steps
    if done and (not state["val"] or state["val"][-1]["step"] != state["step"]):
        validate()
    phase.update(end_step=state["step"], seconds=round(time.time() - t_inv, 1),
                 cpu_seconds=round(time.process_time() - t_cpu, 1))
    save()
    log(f"[{'done' if done else 'paused'}] step {state['step']}/{steps}, {state['segments']} segments, "
        f"{state['elapsed'] / 60:.1f} min in all; checkpoint {ckpt}")
    summary = {"variant": args.variant, "steps": state["step"], "step_budget": steps, "done": done,
               "segments": state["segments"], "train_minutes": state["elapsed"] / 60,
               "final_train": state["history"][-1] if state["history"] else None,
               "final_val": state["val"][-1] if state["val"] else None, "training_data": data_version,
               "manifest_sha256_16": data_hash, "locations": train.locations(), "skipped_locations": train.skipped}
    if done and not args.no_export:
        from .export import bench, check_export, export_onnx, make_spec
        out = Path(args.export) if args.export else (run_dir / onnx_name if args.quick else run_dir / onnx_name)
        core_cpu = core.to("cpu")
        export_onnx(core_cpu, out, make_spec(core_cpu, args.variant, data_version, training=training_record(state, recipe, data_hash)))
        err = check_export(core_cpu, out)
        b = bench(out)
        summary.update({"onnx": str(out), "onnx_bytes": out.stat().st_size, "onnx_max_abs_err": err, "bench": b})
        log(f"[export] {out} ({out.stat().st_size / 1e6:.2f} MB), torch vs onnxruntime max |diff| {err:.2e}, "
            f"{b['us_per_agent']:.1f} us/agent at batch {b['batch']} (1 thread)")
        if args.eval_segments > 0:
            from .evaluate import evaluate
            summary["eval"] = evaluate(core_cpu, val, maps, args.eval_segments, log=log)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


@contextlib.contextmanager
def stop_on_signals(log):
    """While the training loop runs, SIGTERM or SIGINT ends it after the step
    under way: the loop sees the flag, and the checkpoint, history and log
    are written as at a pause, so `kill PID` loses nothing (the work since
    the last 5-minute checkpoint was lost before). A second signal stops at
    once. The earlier handlers come back afterwards. Off the main thread
    (where Python takes no handlers) the flag simply stays down."""
    flag = {"requested": False}

    def handler(signum, frame):
        if flag["requested"]:
            raise KeyboardInterrupt
        flag["requested"] = True
        log(f"[signal] {signal.Signals(signum).name}: stopping after this step")

    previous = {}
    try:
        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:
        pass
    try:
        yield flag
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def training_record(state, recipe, data_hash) -> dict:
    """What the exported model's citra.spec says about how it was trained."""
    return {"steps": state["step"], "segments_seen": state["segments"], "train_minutes": round(state["elapsed"] / 60, 1),
            "recipe": recipe, "manifest_sha256_16": data_hash,
            "phases": [{k: p.get(k) for k in ("start_step", "end_step", "device", "commit", "seconds")} for p in state["phases"]]}


def save_replacing(path, write):
    """Writes `path` by calling `write` on a file beside it (its name + .tmp), then
    renames that into place: a commit taken while the run trains, or a gate waiting
    for a snapshot, never reads half a file."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def write_history(run_dir, variant, state, recipe):
    save_replacing(run_dir / "history.json", lambda tmp: tmp.write_text(json.dumps(
        {"variant": variant, "recipe": recipe, "step": state["step"], "segments": state["segments"],
         "phases": state["phases"], "val": state["val"], "history": state["history"]}, indent=0, default=str)))
