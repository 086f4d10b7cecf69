"""The whole generation: maps, simulation jobs (2 processes), shards and
manifest. Entry point: scripts/make_dataset.py."""
from __future__ import annotations

import json
import math
import os
import shutil
import time
import traceback
import zlib
from dataclasses import dataclass, asdict, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from . import DATASET_VERSION, __version__
from .locations import Location, all_locations, build_location_map, quick_locations
from .loader import manifest_content_hash
from .maps import light_table, net_stats
from .shards import write_shard
from .tracks import cut_segments


@dataclass
class SplitPlan:
    runs: int
    warmup_extra: float   # s added to the location's warmup (other time window)
    duration: float       # s recorded per run
    seg_len: int          # frames
    stride: int           # frames between window starts
    egos: int             # egos per window


FULL = {"train": SplitPlan(3, 0.0, 360.0, 40, 20, 3),
        "val": SplitPlan(1, 240.0, 240.0, 80, 40, 1),
        "ood": SplitPlan(2, 0.0, 300.0, 80, 40, 2)}
# The supplement with stopped cars (`make_dataset.py --stops SHARE`): new
# traffic (its own seeds) on the maps of an existing build, train cut as
# v1-8s's (8 s windows every 2 s), one run per location; a val split to
# watch it, no ood.
STOPS = {"train": SplitPlan(1, 0.0, 360.0, 80, 20, 3),
         "val": SplitPlan(1, 240.0, 240.0, 80, 40, 1)}
QUICK = {"train": SplitPlan(1, 0.0, 90.0, 40, 20, 2),
         "val": SplitPlan(1, 60.0, 60.0, 80, 40, 1),
         "ood": SplitPlan(1, 0.0, 60.0, 80, 40, 1)}


def stable_seed(*parts) -> int:
    return zlib.crc32("/".join(map(str, parts)).encode()) & 0x7FFFFFFF


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version
    out = {"citra_data": __version__}
    for p in ("eclipse-sumo", "sumolib", "commonroad-dataset-converter", "commonroad-sumo", "commonroad-io",
              "py123d", "numpy", "pyarrow"):
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = None
    return out


# ------------------------------------------------------------- maps phase

def _map_job(args):
    loc, root = args
    out = Path(root) / "maps" / f"{loc.name}.net.xml"
    tmp = Path(root) / "_work" / "maps" / loc.name
    t = time.time()
    try:
        info = build_location_map(loc, out, tmp)
        st = net_stats(out)
        if st["lane_km"] <= 0:
            raise RuntimeError("net has no lanes for passenger cars")
        ids, _, _, _ = light_table(out)
        res = {"ok": True, **info, **st, "lights": int(len(ids))}
    except Exception as e:  # recorded in the manifest
        if out.exists():
            out.unlink()
        res = {"ok": False, "error": f"{type(e).__name__}: {str(e)[:300]}"}
    shutil.rmtree(tmp, ignore_errors=True)
    res["seconds"] = round(time.time() - t, 2)
    return loc.name, res


# ------------------------------------------------------------- run phase

def _rates(loc: Location, st: dict, rng: np.random.Generator, phases: int = 3) -> tuple[list, str, float, float]:
    """Insertion rates (veh/s) per phase, from free flow to congested, the
    fringe factor, min trip distance and warmup for a location."""
    km = st["lane_km"]
    if km < 2.5 or loc.category == "commonroad":
        rates = list(np.exp(rng.uniform(math.log(0.06), math.log(0.7), phases)))
        return rates, "max", 20.0, 60.0
    dens = np.exp(rng.uniform(math.log(30.0), math.log(300.0), phases))  # veh / h / lane-km
    rates = list(np.clip(dens * km / 3600.0, 0.15, 2.5))
    warm = float(np.clip(60.0 + 8.0 * km, 90.0, 300.0))
    return rates, "5", 50.0, warm


def _run_job(args):
    from .traffic import RunConfig, run_sumo
    loc, split, k, plan, st, root, keep, stops = args
    # a supplement with stops draws other traffic than the build it extends
    seed = stable_seed(loc.name, split, k) if stops <= 0 else stable_seed(loc.name, split, k, "stops", stops)
    rng = np.random.default_rng(seed)
    rates, fringe, mind, warm = _rates(loc, st, rng)
    cfg = RunConfig(loc.name, Path(root) / "maps" / f"{loc.name}.net.xml", seed % 1000003,
                    warm + plan.warmup_extra, plan.duration, rates, fringe, mind, stop_share=stops)
    work = Path(root) / "_work" / "runs" / f"{loc.name}_{split}_{k}"
    t = time.time()
    rec = {"location": loc.name, "split": split, "run": k, "seed": cfg.seed, "rates_veh_per_s": [round(r, 4) for r in rates],
           "warmup_s": cfg.warmup, "duration_s": cfg.duration}
    try:
        try:
            run, info = run_sumo(cfg, work)
            if info.get("vehicles_recorded", 0) == 0:
                raise RuntimeError("no vehicle was simulated")
        except RuntimeError:
            if fringe != "max":
                raise
            # some converted sites have no usable fringe: let trips start anywhere
            cfg.fringe_factor, cfg.min_distance = "10", 0.0
            rec["fringe_fallback"] = True
            run, info = run_sumo(cfg, work)
        t_sim = time.time() - t
        seg, drops = cut_segments(run, plan.seg_len, plan.stride, plan.egos, rng=rng)
        rel = Path(split) / loc.name / f"run{k:02d}.npz"
        (Path(root) / rel).parent.mkdir(parents=True, exist_ok=True)
        meta = {"location": loc.name, "split": split, "run": k, "seed": cfg.seed, "source": "sumo",
                "map": f"maps/{loc.name}.net.xml", "category": loc.category, "segment_frames": plan.seg_len}
        if len(seg):
            write_shard(Path(root) / rel, run, seg, meta)
        rec.update(ok=True, shard=str(rel) if len(seg) else None, segments=len(seg), drops=drops, **info,
                   sim_seconds=round(t_sim, 2))
    except Exception as e:
        rec.update(ok=False, error=f"{type(e).__name__}: {str(e)[-400:]}", trace=traceback.format_exc()[-800:])
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    rec["seconds"] = round(time.time() - t, 2)
    return rec


def _copied_map_job(args):
    """The maps phase of a supplement: the existing build's net, copied."""
    loc, root, src = args
    out = Path(root) / "maps" / f"{loc.name}.net.xml"
    shutil.copyfile(Path(src) / "maps" / f"{loc.name}.net.xml", out)
    st = net_stats(out)
    ids, _, _, _ = light_table(out)
    return loc.name, {"ok": True, "copied_from": Path(src).name, **st, "lights": int(len(ids))}


def generate(root: Path, quick: bool = False, procs: int = 2, only=None, keep_work: bool = False, log=print,
             stops: float = 0.0, maps_from: Path | None = None, train_frames: int | None = None,
             more_runs: int = 0) -> dict:
    """Build a dataset under root. With stops > 0 it is a supplement: that
    share of trips halts once in a lane, on the maps of the build at
    maps_from (required), for the locations that build has a map of."""
    if (stops > 0 or more_runs > 0) and maps_from is None:
        raise ValueError("a supplement needs maps_from (the build whose maps it uses)")
    if stops > 0 and more_runs > 0:
        raise ValueError("a supplement is either stops or more runs")
    t0 = time.time()
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    for d in ("train", "val", "ood", "maps", "_work"):
        shutil.rmtree(root / d, ignore_errors=True)
    (root / "maps").mkdir()
    locs = quick_locations() if quick and not only else all_locations()
    if only:
        locs = [l for l in locs if l.name in set(only)]
    own = QUICK if quick else FULL    # this build's plans (a more-runs supplement continues them)
    plans = dict(own)
    if train_frames:   # longer training segments (v1-8s: 80 frames, 8 s), the rest of the plan as it is
        plans["train"] = replace(plans["train"], seg_len=int(train_frames))
    ctx = get_context("fork")
    if maps_from is not None:
        locs = [l for l in locs if l.role == "train" and (Path(maps_from) / "maps" / f"{l.name}.net.xml").exists()]
        plans = dict(STOPS) if not quick else {"train": QUICK["train"], "val": QUICK["val"]}
        if more_runs > 0:   # more of the build's own traffic: train runs after its last, nothing else
            plans = {"train": replace(own["train"], runs=int(more_runs), seg_len=int(train_frames or own["train"].seg_len))}
        with ctx.Pool(procs) as pool:
            maps = dict(pool.imap(_copied_map_job, [(l, str(root), str(maps_from)) for l in locs]))
    else:
        with ctx.Pool(procs) as pool:
            maps = dict(pool.imap(_map_job, [(l, str(root)) for l in locs]))
    for n, r in maps.items():
        log(f"map {n}: {'ok' if r['ok'] else r['error']}")
    ok = [l for l in locs if maps[l.name]["ok"]]
    jobs = []
    # a more-runs supplement continues the build's run numbers, so its seeds are new ones
    first_run = own["train"].runs if more_runs > 0 else 0
    for l in ok:
        splits = ["train", "val"] if l.role == "train" else ["ood"]
        for sp in [x for x in splits if x in plans]:
            for k in range(first_run, first_run + plans[sp].runs):
                jobs.append((l, sp, k, plans[sp], maps[l.name], str(root), keep_work, stops))
    # biggest nets first (load balancing)
    jobs.sort(key=lambda j: (-j[4]["lane_km"], j[0].name, j[1], j[2]))
    t1 = time.time()
    runs = []
    with ctx.Pool(procs, maxtasksperchild=8) as pool:
        for rec in pool.imap_unordered(_run_job, jobs):
            runs.append(rec)
            log(f"[{time.time() - t0:7.1f}s] {rec['location']} {rec['split']} run{rec['run']}: "
                + (f"{rec['segments']} segments, drops {rec['drops']}, {rec['seconds']}s" if rec["ok"] else rec["error"]))
    runs.sort(key=lambda r: (r["location"], r["split"], r["run"]))
    shutil.rmtree(root / "_work", ignore_errors=True)
    counts = {}
    for r in runs:
        if r["ok"]:
            c = counts.setdefault(r["split"], {}).setdefault(r["location"], 0)
            counts[r["split"]][r["location"]] = c + r["segments"]
    totals = {sp: sum(v.values()) for sp, v in counts.items()}
    drops = {}
    for r in runs:
        for k, v in (r.get("drops") or {}).items():
            drops.setdefault(r["split"], {}).setdefault(k, 0)
            drops[r["split"]][k] += v
    manifest = {
        "dataset": f"citra-sim-{DATASET_VERSION}" if maps_from is None else
                   f"citra-sim-{'more' if more_runs > 0 else 'stops'}-on-{Path(maps_from).name}",
        "quick": quick, "dt": 0.1,
        "conventions": {"frame": "SUMO net frame (raw .net.xml shape coordinates, netOffset not applied), metres",
                        "position": "bounding-box centre", "heading": "radians CCW from +x",
                        "classes": {"0": "car", "1": "van", "2": "truck", "3": "bus", "4": "motorcycle"},
                        "lights": {"id": "{tlLogicId}:{linkIndex}", "0": "off", "1": "red", "2": "yellow", "3": "green"},
                        "lr": "box centre to rear axle; SUMO gives none: 0.39 L car, 0.36 van, 0.30 truck, 0.25 bus, 0.35 motorcycle"},
        "plans": {k: asdict(v) for k, v in plans.items()},
        **({"supplement": {"stop_share": stops, **({"more_runs": more_runs, "first_run": first_run} if more_runs else {}),
                           "maps_from": Path(maps_from).name,
                           "maps_from_hash": manifest_content_hash(Path(maps_from))}} if maps_from is not None else {}),
        "versions": _versions(),
        "locations": {l.name: {"category": l.category, "role": l.role, "source": l.source, "dataset": l.dataset,
                               "map": f"maps/{l.name}.net.xml" if maps[l.name]["ok"] else None, **maps[l.name]}
                      for l in locs},
        "segments": counts, "totals": totals, "drops": drops,
        "runs": runs,
        "generation_seconds": round(time.time() - t0, 1), "simulation_phase_seconds": round(time.time() - t1, 1),
        "processes": procs,
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    return manifest
