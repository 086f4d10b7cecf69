"""Training loop: ELBO with closed-loop ego rollouts, classmates forcing and
Control-ITRA conditions. Entry point: onnx/scripts/train.py (see --help).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from .conditions import ConditionConfig, make_conditions
from .data import SceneBatch, SegmentPool, dataset_version
from .model import Core, ModelConfig, count_params, macs_per_agent
from .render import ROOT, MapCache
from .rollout import LossConfig, displacement, perturb_start, rollout

VARIANTS = {
    "itra": ("none", "itra.onnx"),
    "control-itra-last-timestep": ("last", "control_itra_last_timestep.onnx"),
    "control-itra": ("sampled", "control_itra.onnx"),
}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--variant", choices=list(VARIANTS), default="control-itra")
    p.add_argument("--minutes", type=float, default=55.0, help="training time budget (wall clock, resumes included)")
    p.add_argument("--quick", action="store_true", help="about a minute on a tiny subset, end to end incl. export")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/ckpt.pt")
    p.add_argument("--run-dir", default=None, help="default runs/<variant> (runs/quick/<variant> with --quick)")
    p.add_argument("--data", default=None, help="dataset root (default onnx/datasets/v1)")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=20)
    p.add_argument("--ckpt-minutes", type=float, default=4.0)
    p.add_argument("--val-minutes", type=float, default=8.0)
    p.add_argument("--val-segments", type=int, default=48)
    p.add_argument("--kl-warmup", type=float, default=0.2, help="fraction of the budget over which beta goes 0 -> 1")
    p.add_argument("--export", default=None, help="ONNX path (default onnx/models/<variant>.onnx; run dir with --quick)")
    p.add_argument("--no-export", action="store_true")
    p.add_argument("--detach-every", type=int, default=None, help="truncated BPTT window through the kinematics (steps; 0 = full)")
    p.add_argument("--p-perturb", type=float, default=None)
    p.add_argument("--free-bits", type=float, default=None)
    p.add_argument("--p-prior", type=float, default=None)
    p.add_argument("--posterior-inputs", choices=["lookahead", "full"], default=None)
    p.add_argument("--lookahead", type=int, default=None)
    p.add_argument("--sigma-pos", type=float, default=None)
    p.add_argument("--eval-segments", type=int, default=120, help="val segments for the final closed-loop evaluation (0: skip)")
    return p.parse_args(argv)


def lr_at(frac, base):
    warm = 0.02
    if frac < warm:
        return base * max(frac / warm, 0.05)
    return base * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, (frac - warm) / (1 - warm)))))


def main(argv=None):
    args = parse(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    cond_strategy, onnx_name = VARIANTS[args.variant]
    run_dir = Path(args.run_dir or (ROOT / "runs" / ("quick" if args.quick else "") / args.variant))
    run_dir.mkdir(parents=True, exist_ok=True)
    log_f = open(run_dir / "train.log", "a")

    def log(msg):
        line = f"{time.strftime('%H:%M:%S')} {msg}"
        print(line, flush=True)
        log_f.write(line + "\n")
        log_f.flush()

    if args.quick:
        args.minutes = min(args.minutes, 0.75)
        args.batch = min(args.batch, 8)
        args.val_segments = min(args.val_segments, 8)
        args.eval_segments = min(args.eval_segments, 8)
        args.log_every = 5
        args.val_minutes = 0.4
    budget = args.minutes * 60.0
    maps = MapCache(Path(args.data) if args.data else Path(__import__("citra_data.loader", fromlist=["x"]).DEFAULT_ROOT))
    t_load = time.time()
    train = SegmentPool("train", args.data, max_shards=3 if args.quick else None, seed=args.seed, maps=maps, log=log)
    val = SegmentPool("val", args.data, max_shards=2 if args.quick else None, seed=args.seed, maps=maps, log=log)
    data_version = dataset_version(args.data)
    log(f"[data] {data_version}: train {len(train)} segments / {len(train.locations())} locations, "
        f"val {len(val)} segments ({time.time() - t_load:.1f} s)")

    mcfg = ModelConfig()
    ccfg = ConditionConfig(strategy=cond_strategy)
    lcfg = LossConfig()
    if args.detach_every is not None:
        lcfg.detach_every = args.detach_every
    if args.p_perturb is not None:
        lcfg.p_perturb = args.p_perturb
    if args.posterior_inputs is not None:
        lcfg.posterior_inputs = args.posterior_inputs
    if args.p_prior is not None:
        lcfg.p_prior = args.p_prior
    if args.free_bits is not None:
        lcfg.free_bits = args.free_bits
    if args.lookahead is not None:
        lcfg.lookahead = args.lookahead
    if args.sigma_pos is not None:
        lcfg.sigma_pos = args.sigma_pos
    core = Core(mcfg)
    opt = torch.optim.Adam(core.parameters(), lr=args.lr)
    state = {"step": 0, "elapsed": 0.0, "segments": 0, "history": [], "val": []}
    rng = np.random.default_rng(args.seed)
    ckpt = run_dir / "ckpt.pt"
    if args.resume and ckpt.exists():
        ck = torch.load(ckpt, weights_only=False)
        core.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        state = ck["state"]
        rng = np.random.default_rng()
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        log(f"[resume] step {state['step']}, {state['elapsed'] / 60:.1f} min done")
    elif args.resume:
        log(f"[resume] no checkpoint in {run_dir}; starting fresh")
    log(f"[model] {args.variant}: {count_params(core)} exported parameters, {macs_per_agent(mcfg)['total'] / 1e6:.2f} M MACs/agent; "
        f"conditions {asdict(ccfg)}; loss {asdict(lcfg)}; batch {args.batch}, lr {args.lr}, budget {args.minutes} min, threads {args.threads}")

    val_segs = val.fixed(args.val_segments)

    def save():
        tmp = run_dir / "ckpt.tmp"
        torch.save({"model": core.state_dict(), "opt": opt.state_dict(), "state": state, "rng": rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(), "model_cfg": mcfg.to_dict(), "variant": args.variant,
                    "args": vars(args)}, tmp)
        os.replace(tmp, ckpt)

    def validate():
        core.eval()
        t0 = time.time()
        vb = SceneBatch(val_segs, maps, T=40)
        vrng = np.random.default_rng(7)
        conds = [make_conditions(s, ccfg, vrng) for s in val_segs]
        with torch.no_grad():
            r = rollout(core, vb, conds, "posterior", T=40, loss_cfg=lcfg)
        g = torch.Generator().manual_seed(7)
        none = [make_conditions(s, ConditionConfig(strategy="none"), vrng) for s in val_segs]
        vb2 = SceneBatch(val_segs, maps, T=40)
        rp = rollout(core, vb2, none, "prior", T=40, gen=g)
        err = displacement(rp["pred"], rp["gt"])
        core.train()
        v = {"step": state["step"], "elapsed": state["elapsed"], "nll_pos": float(r["nll_pos"]),
             "nll_heading": float(r["nll_heading"]), "nll_speed": float(r["nll_speed"]), "kl": float(r["kl"]),
             "elbo": float(r["nll_pos"] + r["nll_heading"] + r["nll_speed"] + r["kl"]),
             "prior_ade": float(err[:, 1:].mean()), "prior_fde": float(err[:, -1].mean()),
             "seconds": time.time() - t0}
        state["val"].append(v)
        log(f"[val] step {v['step']} -ELBO/step {v['elbo']:.3f} (pos {v['nll_pos']:.3f} head {v['nll_heading']:.3f} "
            f"speed {v['nll_speed']:.3f} kl {v['kl']:.3f}) prior-rollout ADE {v['prior_ade']:.2f} m FDE {v['prior_fde']:.2f} m "
            f"({v['seconds']:.0f} s)")

    core.train()
    t_start = time.time() - state["elapsed"]
    last_ckpt = last_val = time.time()
    if not state["val"]:
        validate()
    agg = {}
    t_log = time.time()
    segs_log = 0
    while True:
        state["elapsed"] = time.time() - t_start
        frac = state["elapsed"] / budget
        if frac >= 1.0:
            break
        for gp in opt.param_groups:
            gp["lr"] = lr_at(frac, args.lr)
        beta = min(1.0, frac / args.kl_warmup) if args.kl_warmup > 0 else 1.0
        segs = train.sample(rng, args.batch)
        batch = SceneBatch(segs, maps)
        conds = [make_conditions(s, ccfg, rng) for s in segs]
        start = perturb_start(batch.ego_gt()[:, 0], rng, lcfg)
        prior_rows = rng.random(len(segs)) < lcfg.p_prior
        r = rollout(core, batch, conds, "posterior", start=start, loss_cfg=lcfg, prior_mask=prior_rows)
        nll = r["nll_pos"] + r["nll_heading"] + r["nll_speed"]
        loss = nll + beta * r["kl_fb"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gn = torch.nn.utils.clip_grad_norm_(core.parameters(), 5.0)
        if torch.isfinite(loss):
            opt.step()
        state["step"] += 1
        state["segments"] += len(segs)
        segs_log += len(segs)
        ade = float(displacement(r["pred"], r["gt"])[:, 1:].mean())
        for k, v in (("loss", loss), ("nll_pos", r["nll_pos"]), ("nll_heading", r["nll_heading"]),
                     ("nll_speed", r["nll_speed"]), ("kl", r["kl"]), ("gnorm", gn)):
            agg.setdefault(k, []).append(float(v.detach()) if torch.is_tensor(v) else float(v))
        agg.setdefault("ade_post", []).append(ade)
        if state["step"] % args.log_every == 0:
            dt = time.time() - t_log
            rec = {k: float(np.mean(v)) for k, v in agg.items()}
            rec.update({"step": state["step"], "elapsed": state["elapsed"], "beta": beta,
                        "lr": opt.param_groups[0]["lr"], "seg_per_s": segs_log / dt})
            state["history"].append(rec)
            log(f"step {rec['step']:6d} {rec['elapsed'] / 60:5.1f}/{args.minutes:.0f} min | loss {rec['loss']:8.3f} "
                f"pos {rec['nll_pos']:7.3f} head {rec['nll_heading']:6.3f} speed {rec['nll_speed']:6.3f} kl {rec['kl']:6.3f} "
                f"beta {beta:.2f} | ADE(q) {rec['ade_post']:.2f} m | gn {rec['gnorm']:.1f} lr {rec['lr']:.1e} | "
                f"{rec['seg_per_s']:.1f} seg/s")
            agg, t_log, segs_log = {}, time.time(), 0
        if time.time() - last_val > args.val_minutes * 60:
            validate()
            last_val = time.time()
        if time.time() - last_ckpt > args.ckpt_minutes * 60:
            save()
            last_ckpt = time.time()
    state["elapsed"] = min(state["elapsed"], budget)
    validate()
    save()
    log(f"[done] {state['step']} steps, {state['segments']} segments, {state['elapsed'] / 60:.1f} min")
    (run_dir / "history.json").write_text(json.dumps({"variant": args.variant, "history": state["history"],
                                                       "val": state["val"], "args": vars(args)}, indent=1))
    summary = {"variant": args.variant, "steps": state["step"], "segments": state["segments"],
               "train_minutes": state["elapsed"] / 60, "final_train": state["history"][-1] if state["history"] else None,
               "final_val": state["val"][-1], "training_data": data_version,
               "train_segments_available": len(train), "locations": train.locations(),
               "skipped_locations": train.skipped}
    if not args.no_export:
        from .export import bench, check_export, export_onnx, make_spec
        out = Path(args.export) if args.export else (run_dir / onnx_name if args.quick else ROOT / "onnx" / "models" / onnx_name)
        export_onnx(core, out, make_spec(core, args.variant, data_version))
        err = check_export(core, out)
        b = bench(out)
        summary.update({"onnx": str(out), "onnx_bytes": out.stat().st_size, "onnx_max_abs_err": err, "bench": b})
        log(f"[export] {out} ({out.stat().st_size / 1e6:.2f} MB), torch vs onnxruntime max |diff| {err:.2e}, "
            f"{b['us_per_agent']:.1f} us/agent at batch {b['batch']} (1 thread)")
    if args.eval_segments > 0:
        from .evaluate import evaluate
        ev = evaluate(core, val, maps, args.eval_segments, log=log)
        summary["eval"] = ev
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    log(f"[summary] {run_dir / 'summary.json'}")
    return summary
