"""The driving-quality gate (issue 10's "Gates", issue 11 item 5): one command,
every number through libcitra, comparable between models.

    onnx/scripts/evaluate.py gate --model FILE [--out DIR] [--quick] [--jobs 2]

Parts (each a list of small jobs run in `--jobs` worker processes):
1. indist: the validation split of onnx/datasets/v2, egos whose recorded
   path over the horizon is longer than 5 m. 8 s without conditions:
   off-road and collision (the library's checks, indist.py); 4 s with W/TS
   (the waypoint and target speed of the horizon's last recorded frame):
   waypoint reach (within 2 m) and target-speed reach (within 1 m/s). The
   recordings replayed through the library give the data's own rates.
2. towns: torchdrivesim's Lanelet2 Town01/03/07/10HD (towns.py), cars
   spawned on lane centre lines, 4 waypoints every 20 m along the lane and
   its successors, target speed 8 m/s, lights from torchdrivesim's
   controller, 20 s. Single-car episodes and 50-car scenes; the same spawns
   driven by pure pursuit (host-driven) give the floor.
3. tde: TorchDriveEnv's five validation cases on torchdrivesim's maps
   (ood.py, maps="lanelet2"), condition W, single- and multi-agent.

Fairness: the segment list, every spawn, light phase and scene seed (the
model's latent noise) derive from fixed seeds and the episode's index only,
never from the model, so two models see the same starts and the same noise
(common random numbers). Standard errors: over segments (indist), episodes
(single car, TDE) or scenes (50-car scenes: cars of one scene are not
independent).

Gates compare the value itself with the threshold (no confidence margin);
the standard error says how far to trust a PASS near the line.
"""
from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import platform
import resource
import time
import zlib
from pathlib import Path

import numpy as np

from . import capi, indist, ood, towns
from .metrics import mean_and_se

ONNX = Path(__file__).resolve().parents[1]
DEFAULT_OUT_ROOT = ONNX / "eval" / "gate"
SEED = 20240611                 # fixed: every list, spawn and noise seed derives from it
STEPS = 200                     # 20 s at 0.1 s
TARGET_SPEED = 8.0              # m/s
BODY = (4.6, 1.9, 0.39 * 4.6)   # length, width, rear axle offset (our data's car convention)
STANDING_PATH_M = 5.0           # a car "stands still" when it travels less than this in the episode

# Sizes: full gate and --quick (a smoke run: every part, a few episodes).
SIZES = {
    "full": {"indist_max_segments": None, "indist_samples": 2, "single_per_town": 250, "scenes_per_town": 8,
             "cars_per_scene": 50, "tde_single_inits": 20, "tde_single_samples": 4, "tde_multi_inits": 10,
             "tde_multi_samples": 2},
    "quick": {"indist_max_segments": 6, "indist_samples": 1, "single_per_town": 3, "scenes_per_town": 1,
              "cars_per_scene": 12, "tde_single_inits": 1, "tde_single_samples": 1, "tde_multi_inits": 1,
              "tde_multi_samples": 1},
}

# (id, label, threshold, "<=" or ">="): issue 10, "Gates".
GATES = [
    ("indist_off_road_8s", "In distribution, moving egos, 8 s, no condition: off-road", 0.05, "<="),
    ("indist_collision_8s", "In distribution, moving egos, 8 s, no condition: collision", 0.02, "<="),
    ("indist_waypoint_reach_4s", "In distribution, moving egos, 4 s, W/TS: waypoint reach", 0.95, ">="),
    ("indist_target_speed_reach_4s", "In distribution, moving egos, 4 s, W/TS: target-speed reach", 0.97, ">="),
    ("towns_single_off_road", "Unseen towns, 1 car with waypoints, 20 s: off-road", 0.10, "<="),
    ("towns_single_waypoints", "Unseen towns, 1 car with waypoints, 20 s: waypoints reached (of those a light-obeying pure pursuit reaches)", 0.95, ">="),
    ("towns_multi_collision", "Unseen towns, 50 cars with waypoints, 20 s: collision (of cars)", 0.10, "<="),
    ("towns_multi_red_lights", "Unseen towns, 50 cars with waypoints, 20 s: red lights run per car", 0.05, "<="),
    ("tde_single_off_road", "TorchDriveEnv Table 3, single agent, W: off-road", 0.20, "<="),
    ("tde_single_waypoints", "TorchDriveEnv Table 3, single agent, W: waypoints reached", 4.54, ">="),
    ("tde_multi_collision", "TorchDriveEnv Table 4, multi-agent, W: collision", 0.11, "<="),
    ("sumo_collisions", "make test-sumo grid, share 0.5: collisions SUMO reports (contacts: --collision.mingap-factor 0)", 2, "<="),
    ("sumo_red_lights", "make test-sumo grid, share 0.5: red lights run by control-itra cars", 3, "<="),
    ("sumo_route_end", "make test-sumo grid, share 0.5: control-itra cars reaching their route's end (fraction)", 0.90, ">="),
]
REPO = ONNX.parent
TRAINING_CARLA_TOWNS = ("Town05", "Town11", "Town12", "Town13", "Town15")


SUMO_SEEDS = (1, 2, 3, 4, 5)   # one run is 27 cars: its counts moved by 7 collisions between two near-equal
                               # models (onnx/eval/gate/shipped_45a7cd1); five seeds cut the Poisson SE by sqrt(5)


def run_sumo(model_path, out: Path, seeds=SUMO_SEEDS) -> dict:
    """The SUMO co-simulation gate: `make test-sumo`'s scenario (3x3
    signalised grid, 60 trips, up to 300 s: every trip to its end, share 0.5)
    with this model, once per seed (the seed picks SUMO's randomness, which
    trips control-itra drives and the model's latent noise; seed 1 is
    `make test-sumo` itself). SUMO's own statistics (--statistic-output,
    junction collisions on) beside the co-simulation report. Counts are
    reported per run (the mean over the seeds), the route-end fraction over
    every control-itra car of every run. Builds the example through make."""
    runs = [_run_sumo_once(model_path, out, seed) for seed in seeds]
    res = {k: sum(r[k] for r in runs) / len(runs) for k in runs[0] if k != "seed"}
    cars = sum(r["citra_vehicles"] for r in runs)
    res["route_end_fraction"] = sum(r["reached_end"] for r in runs) / cars if cars else float("nan")
    res["seeds"] = list(seeds)
    res["runs"] = runs
    return res


def _run_sumo_once(model_path, out: Path, seed: int) -> dict:
    import re
    import subprocess
    # capi.latent_scale(): evaluate.py --latent-scale reaches the co-simulation's cars as well
    r = subprocess.run(["make", "-s", "test-sumo", f"SUMO_MODEL={Path(model_path).resolve()}", f"SUMO_SEED={seed}",
                        f"SUMO_LATENT_SCALE={capi.latent_scale()!r}"],
                       cwd=REPO, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"make test-sumo failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    report = (REPO / "build/sumo/report.txt").read_text()
    stats = (REPO / "build/sumo/stats.xml").read_text()
    (out / ("sumo_report.txt" if seed == 1 else f"sumo_report_seed{seed}.txt")).write_text(report)

    def num(pattern, text):
        m = re.search(pattern, text)
        if not m:
            raise RuntimeError(f"co-simulation output has no match for {pattern!r}")
        return float(m.group(1))
    citra = num(r"vehicles\s+control-itra (\d+)", report)
    res = {"seed": seed, "citra_vehicles": citra, "sumo_vehicles": num(r"vehicles\s+control-itra \d+, SUMO (\d+)", report),
           "red_lights": num(r"red lights run\s+control-itra (\d+)", report),
           "reached_end": num(r"reached route end\s+control-itra (\d+)", report),
           "abandoned": num(r"citra cars abandoned\s+(\d+)", report),
           "citra_collision_events": num(r"collisions\s+control-itra (\d+)", report),
           # contacts: make test-sumo runs SUMO with --collision.mingap-factor 0 (SUMO's default rule
           # counts every lane gap under the follower's minGap, 2.5 m; onnx/EVAL.md)
           "sumo_collisions": num(r'<safety collisions="(\d+)"', stats),
           "sumo_emergency_braking": num(r'emergencyBraking="(\d+)"', stats),
           "sumo_emergency_stops": num(r'emergencyStops="(\d+)"', stats),
           "sumo_teleports": num(r'<teleports total="(\d+)"', stats)}
    res["route_end_fraction"] = res["reached_end"] / citra if citra else float("nan")
    return res


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


def default_out(model_path) -> Path:
    return DEFAULT_OUT_ROOT / Path(model_path).stem


def _seed(*parts) -> int:
    """A 32-bit seed from strings/ints (stable across runs and machines)."""
    return zlib.crc32("/".join(str(p) for p in (SEED, *parts)).encode()) & 0xFFFFFFFF


# --- in distribution ------------------------------------------------------------

def _check_location(loc: str):
    # CARLA locations must be allowed towns: the evaluation towns or the training towns of the dataset
    if loc.lower().startswith("carla_") and loc[len("carla_"):] not in towns.TOWNS + TRAINING_CARLA_TOWNS:
        raise ValueError(f"segment location {loc}: not an allowed CARLA town (reserved for an acceptance test?)")


def indist_lists(root, max_segments=None, split="val"):
    """The fixed segment lists: every segment of the split (sorted by shard
    and index) whose ego's recorded path over the horizon exceeds 5 m; for
    8 s and for 4 s. With max_segments, a seeded subset of each (sorted).
    split "val": the gated in-distribution part; "ood": the held-out
    locations (reported, not gated)."""
    from citra_data.loader import Shard, list_shards
    lists = {80: [], 40: []}
    for p in list_shards(split, root):
        sh = Shard(p, root)
        _check_location(sh.meta["location"])
        for i in range(len(sh)):
            seg = sh.segment(i)
            for H in lists:
                if seg.states.shape[1] >= H:
                    xy = seg.states[0, :H, :2]
                    if np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() > indist.MOVING_PATH_M:
                        lists[H].append((str(p.relative_to(root)), i))
    if max_segments is not None:
        for H, refs in lists.items():
            rng = np.random.default_rng(_seed("indist", H) if split == "val" else _seed(split, H))
            pick = sorted(rng.choice(len(refs), size=min(max_segments, len(refs)), replace=False))
            lists[H] = [refs[k] for k in pick]
    return lists


def _indist_jobs(model_path, root, lists, samples, chunk=60, part="indist"):
    jobs = []
    for name, cond, H in [("model", "-", 80), ("model", "W/TS", 40), ("data", "-", 80)]:
        refs = lists[H]
        for c in range(0, len(refs), chunk):
            jobs.append({"part": part, "who": name, "cond": cond, "T": H,
                         "job": {"model_path": str(model_path), "model_name": "data" if name == "data" else "gate",
                                 "cond": cond, "T": H, "horizons": [H], "refs": refs[c:c + chunk],
                                 "samples": samples, "root": str(root)},
                         "cost": len(refs[c:c + chunk]) * H * (2e-4 * samples if name == "model" else 4e-5)})
    return jobs


def _run_indist(spec):
    r = indist.run_job(spec["job"])
    return {"part": spec["part"], "who": spec["who"], "cond": spec["cond"], "T": spec["T"],
            "per_seg": r["per_seg"][spec["T"]], "errors": r["errors"]}


def _summarise_indist(results, lists):
    out = {}
    for who, cond, H in [("model", "-", 80), ("model", "W/TS", 40), ("data", "-", 80)]:
        ps = [d for r in results if (r["who"], r["cond"], r["T"]) == (who, cond, H) for d in r["per_seg"]]
        errs = [e for r in results if (r["who"], r["cond"], r["T"]) == (who, cond, H) for e in r["errors"]]
        row = {"segments": len(ps), "segments_listed": len(lists[H]), "errors": errs}
        for k in ["off_road_rate", "collision_rate", "collision_sync_rate", "red_light_rate", "waypoint_reach_rate",
                  "target_speed_reach_rate", "ADE", "FDE", "miss_rate"]:
            vals = [d[k] for d in ps if k in d]
            if vals:
                row[k], row[k + "_se"] = mean_and_se(vals)
        out[f"{who}|{cond}|{H // 10}s"] = row
    return out


# --- unseen towns ---------------------------------------------------------------

_ENV = {}


def town_env(town):
    """(library, map, lanes, light program) for a town, once per process."""
    if town not in _ENV:
        lib = capi.Citra()
        tf = towns.town_files(town)
        m = lib.load_map(tf.osm, left_handed=True)
        lanes = towns.Lanes(tf.osm)
        _ENV[town] = (lib, m, lanes, towns.LightProgram(m, tf.stoplines, tf.controller))
    return _ENV[town]


# who drives the towns' episodes: the model, the pure-pursuit floor (ignores
# lights and cars) and, in single-car episodes, the floor that obeys lights
TOWN_DRIVERS = ["model", "pure_pursuit", "lawful"]

_STOP_LINES = {}


def map_stop_lines(m):
    """(a, b, direction, light index) of every stop line of map m, as the
    library checks red lights against them."""
    if id(m) not in _STOP_LINES:
        _STOP_LINES[id(m)] = [(sl.a, sl.b, sl.direction, j) for j in range(len(m.light_ids))
                              for sl in m.light_stop_lines(j)]
    return _STOP_LINES[id(m)]


_MODELS = {}


def _model(path):
    if path not in _MODELS:
        _MODELS[path] = capi.Citra().load_model(path)
    return _MODELS[path]


def town_episode_setup(town, kind, index, n_cars):
    """Spawns and light states of one episode: a function of (town, kind,
    index) only (common random numbers)."""
    lib, m, lanes, prog = town_env(town)
    rng = np.random.default_rng(_seed("towns", town, kind, index))
    spawns = towns.spawn_cars(lanes, n_cars, rng, route_len=STEPS * 0.1 * TARGET_SPEED + 40.0)
    lights = prog.states(STEPS, rng)
    return spawns, lights, _seed("towns", town, kind, index, "scene")


def drive(m, spawns, lights, scene_seed, model=None, steps=STEPS, target_speed=TARGET_SPEED, lawful=False):
    """Runs one episode: every car model-driven (model given) or driven by
    pure pursuit as a host agent (model None; `lawful`: the pure pursuit
    that stops at red lights). Returns per-car records.
    target_speed None: the model's cars get no target speed (a diagnosis;
    the gate always gives one)."""
    sc = capi.Scene(model, m, seed=scene_seed)
    mode = capi.MODE_MODEL if model is not None else capi.MODE_HOST
    ids = []
    for s in spawns:
        i = sc.add_agent(BODY, s.state, mode)
        sc.set_waypoints(i, s.waypoints)
        if target_speed is not None:
            sc.set_target_speed(i, target_speed)
        ids.append(i)
    if model is not None:
        pp = None
    elif lawful:
        lines = map_stop_lines(m)
        pp = [towns.LawfulPurePursuit(s.route, BODY, lines, TARGET_SPEED) for s in spawns]
    else:
        pp = [towns.PurePursuit(s.route, BODY, TARGET_SPEED) for s in spawns]
    idarr = np.array(ids, dtype=np.uint64)
    state = np.array([s.state for s in spawns], dtype=np.float64)
    path = np.zeros(len(spawns))
    for t in range(steps):
        sc.set_lights(lights[t])
        if pp is not None:
            nxt = np.ascontiguousarray([c.step(x, lights[t]) if lawful else c.step(x) for c, x in zip(pp, state)])
            sc.set_states(idarr, nxt)
        sc.step()
        by_id = {r.id: r.state for r in sc.reports()}
        new = np.array([[by_id[i].x, by_id[i].y, by_id[i].heading, by_id[i].speed] for i in ids])
        path += np.hypot(*(new[:, :2] - state[:, :2]).T)
        state = new
    reps = {r.id: r for r in sc.reports()}
    out = []
    for k, i in enumerate(ids):
        r = reps[i]
        out.append({"off_road": r.off_road_steps > 0, "collision": r.collision_steps > 0,
                    "red_lights": int(r.red_light_violations), "waypoints": r.waypoints_reached / max(1, r.waypoints_total),
                    "waypoints_reached": int(r.waypoints_reached),
                    "standing": bool(path[k] < STANDING_PATH_M), "path_m": float(path[k])})
    return out


def _run_towns(spec):
    """spec: town, kind ("single" or "multi"), indices, n_cars, model_path."""
    lib, m, lanes, prog = town_env(spec["town"])
    model = _model(spec["model_path"])
    eps = []
    for idx in spec["indices"]:
        spawns, lights, seed = town_episode_setup(spec["town"], spec["kind"], idx, spec["n_cars"])
        rec = {"index": idx, "cars": len(spawns),
               "starts": [[round(float(v), 3) for v in s.state] for s in spawns]}
        rec["model"] = drive(m, spawns, lights, seed, model)
        rec["pure_pursuit"] = drive(m, spawns, lights, seed, None)
        if spec["kind"] == "single":
            # the floor that waits at red lights: what a lawful driver reaches in 20 s
            rec["lawful"] = drive(m, spawns, lights, seed, None, lawful=True)
            for who in TOWN_DRIVERS:
                for car, ref in zip(rec[who], rec["lawful"]):
                    car["waypoints_of_lawful"] = waypoints_of_reference(car, ref)
        eps.append(rec)
    return {"part": "towns", "town": spec["town"], "kind": spec["kind"], "episodes": eps}


def _towns_jobs(model_path, sizes, chunk=25):
    jobs = []
    for town in towns.TOWNS:
        n = sizes["single_per_town"]
        for c in range(0, n, chunk):
            idx = list(range(c, min(n, c + chunk)))
            jobs.append({"part": "towns", "town": town, "kind": "single", "indices": idx, "n_cars": 1,
                         "model_path": str(model_path), "cost": len(idx) * 0.17})
        for s in range(sizes["scenes_per_town"]):
            jobs.append({"part": "towns", "town": town, "kind": "multi", "indices": [s], "n_cars": sizes["cars_per_scene"],
                         "model_path": str(model_path), "cost": sizes["cars_per_scene"] * 0.12})
    return jobs


CAR_METRICS = ["off_road", "collision", "red_lights", "waypoints", "standing", "waypoints_of_lawful"]


def waypoints_of_reference(car, ref) -> float:
    """The waypoints a car reached as a share of those the reference car (the
    light-obeying pure pursuit on the same spawn and lights) reached, at most
    1: waiting at a red light costs nothing, running it gains nothing. The
    plain fraction would ask more than a lawful driver can do: on Town01 the
    light-obeying floor reaches ~0.91 of the 4 waypoints in 20 s."""
    n = ref["waypoints_reached"]
    return min(car["waypoints_reached"], n) / n if n else 1.0


def _rates(cars):
    return {k: float(np.mean([float(c[k]) for c in cars if k in c])) if any(k in c for c in cars) else float("nan")
            for k in CAR_METRICS}


def _summarise_towns(results):
    out = {}
    for kind in ["single", "multi"]:
        per_town = {}
        for town in towns.TOWNS:
            eps = sorted((e for r in results if r["town"] == town and r["kind"] == kind for e in r["episodes"]),
                         key=lambda e: e["index"])
            if not eps:
                continue
            row = {"episodes": len(eps), "cars": int(sum(e["cars"] for e in eps))}
            for who in [w for w in TOWN_DRIVERS if w in eps[0]]:
                # one unit per episode: a car (single) or a scene's mean over its cars (multi)
                units = [_rates(e[who]) for e in eps if e[who]]
                row[who] = {}
                for k in CAR_METRICS:
                    row[who][k], row[who][k + "_se"] = mean_and_se([u[k] for u in units])
            per_town[town] = row
        allr = {"episodes": sum(v["episodes"] for v in per_town.values()), "cars": sum(v["cars"] for v in per_town.values())}
        for who in [w for w in TOWN_DRIVERS if all(w in per_town[t] for t in per_town)]:
            # towns weigh equally: mean of the town means, SE from the towns' SEs
            allr[who] = {}
            for k in CAR_METRICS:
                vals = [per_town[t][who][k] for t in per_town]
                ses = [per_town[t][who][k + "_se"] for t in per_town]
                allr[who][k] = float(np.mean(vals)) if vals else float("nan")
                allr[who][k + "_se"] = float(math.sqrt(sum(s * s for s in ses)) / len(ses)) if ses else float("nan")
        out[kind] = {"towns": per_town, "all": allr}
    return out


# --- TorchDriveEnv on torchdrivesim's maps --------------------------------------------

def _tde_jobs(model_path, sizes, whl, ego_policy=None):
    jobs = []
    for multi, ni, ns in [(False, sizes["tde_single_inits"], sizes["tde_single_samples"]),
                          (True, sizes["tde_multi_inits"], sizes["tde_multi_samples"])]:
        parts = 2 if ni >= 4 else 1
        for case in range(len(ood.CASE_NAMES)):
            for p in range(parts):
                inits = list(range(ni))[p::parts]
                jobs.append({"part": "tde", "multi": multi,
                             "job": {"model_path": str(model_path), "wheel": str(whl), "maps": "lanelet2", "multi": multi,
                                     "case": case, "inits": inits, "samples": ns, "conds": [("W", None)], "seed": SEED,
                                     "ego_policy": ego_policy},
                             "cost": len(inits) * ns * (2.0 if multi else 0.1)})
    return jobs


def _run_tde(spec):
    r = ood.run_job(spec["job"])
    eps = [{k: e[k] for k in ["case", "init", "sample", "steps", "termination", "collision", "off_road", "red_light",
                              "waypoints_reached", "return", "return_cutoff_0.5", "agents"]} for e in r["episodes"]]
    return {"part": "tde", "multi": spec["multi"], "episodes": eps, "checks": r["checks"], "errors": r["errors"]}


def _summarise_tde(results):
    out = {}
    for multi, name in [(False, "single"), (True, "multi")]:
        eps = [e for r in results if r["multi"] == multi for e in r["episodes"]]
        checks = [c for r in results if r["multi"] == multi for c in r["checks"]]
        off_start = {(c["case"], c["init"]) for c in checks if c["ego_start_off_road"]}
        on = [e for e in eps if (e["case"], e["init"]) not in off_start]
        row = {"episodes": len(eps), "inits": len(checks), "starts_off_road": len(off_start),
               "errors": [x for r in results if r["multi"] == multi for x in r["errors"]],
               "traffic_dropped": int(sum(c["traffic_dropped"] for c in checks)),
               "agents_mean": float(np.mean([c["agents"] for c in checks])) if checks else float("nan")}
        # Gated: episodes whose start is on road by the library's test (a start
        # already off road ends the episode at step 1 whatever the model does);
        # "all_starts" keeps TorchDriveEnv's rule of counting every episode.
        for key, sel in [("on_road_starts", on), ("all_starts", eps)]:
            row[key] = ood.summarise(sel) if sel else {}
        row["per_case"] = {ood.CASE_NAMES[c]: ood.summarise([e for e in on if e["case"] == c])
                           for c in range(len(ood.CASE_NAMES)) if any(e["case"] == c for e in on)}
        out[name] = row
    return out


# --- orchestration ---------------------------------------------------------------

def _run(spec):
    t0, c0 = time.time(), time.process_time()
    fn = {"indist": _run_indist, "ood": _run_indist, "towns": _run_towns, "tde": _run_tde}[spec["part"]]
    r = fn(spec)
    r["wall_s"], r["cpu_s"] = time.time() - t0, time.process_time() - c0
    return r


def _pool(specs, procs):
    if procs <= 1:
        for s in specs:
            yield _run(s)
        return
    with mp.get_context("spawn").Pool(procs, maxtasksperchild=None) as pool:
        yield from pool.imap_unordered(_run, specs)


def _dataset_id(dataset: dict) -> str:
    """The data's content hash (manifest without timings); reports before it
    had only the manifest file's sha256."""
    if "content_sha256_16" in dataset:
        return f"content hash {dataset['content_sha256_16']}"
    return f"manifest sha256 {dataset['manifest_sha256'][:16]}…"


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for b in iter(lambda: f.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def gate_values(indist_s, towns_s, tde_s, sumo_s=None):
    """Gate id -> (value, se, n)."""
    v = {}
    if sumo_s:
        k = len(sumo_s.get("seeds", [1]))          # reports before the seeds were one run (seed 1)
        n = int(round(sumo_s["citra_vehicles"] * k))
        f = sumo_s["route_end_fraction"]
        # counts per run, the mean of k seeded runs: Poisson standard errors (sqrt of the total count, over k)
        v["sumo_collisions"] = (sumo_s["sumo_collisions"], math.sqrt(sumo_s["sumo_collisions"] * k) / k, n)
        v["sumo_red_lights"] = (sumo_s["red_lights"], math.sqrt(sumo_s["red_lights"] * k) / k, n)
        v["sumo_route_end"] = (f, math.sqrt(f * (1 - f) / n) if n else float("nan"), n)
    if indist_s:
        r8, r4 = indist_s["model|-|8s"], indist_s["model|W/TS|4s"]
        for gid, row, k in [("indist_off_road_8s", r8, "off_road_rate"), ("indist_collision_8s", r8, "collision_rate"),
                            ("indist_waypoint_reach_4s", r4, "waypoint_reach_rate"),
                            ("indist_target_speed_reach_4s", r4, "target_speed_reach_rate")]:
            v[gid] = (row.get(k, float("nan")), row.get(k + "_se", float("nan")), row["segments"])
    if towns_s:
        s, mu = towns_s["single"]["all"], towns_s["multi"]["all"]
        v["towns_single_off_road"] = (s["model"]["off_road"], s["model"]["off_road_se"], s["episodes"])
        v["towns_single_waypoints"] = (s["model"]["waypoints_of_lawful"], s["model"]["waypoints_of_lawful_se"], s["episodes"])
        v["towns_multi_collision"] = (mu["model"]["collision"], mu["model"]["collision_se"], mu["episodes"])
        v["towns_multi_red_lights"] = (mu["model"]["red_lights"], mu["model"]["red_lights_se"], mu["episodes"])
    if tde_s:
        s, mu = tde_s["single"]["on_road_starts"], tde_s["multi"]["on_road_starts"]
        if s:
            v["tde_single_off_road"] = (s["off_road_rate"], s["off_road_rate_se"], s["episodes"])
            v["tde_single_waypoints"] = (s["avg_waypoints"], s["avg_waypoints_se"], s["episodes"])
        if mu:
            v["tde_multi_collision"] = (mu["collision_rate"], mu["collision_rate_se"], mu["episodes"])
    return v


def judge(values):
    rows = []
    for gid, label, thr, op in GATES:
        val, se, n = values.get(gid, (float("nan"), float("nan"), 0))
        ok = (not math.isnan(val)) and (val <= thr if op == "<=" else val >= thr)
        rows.append({"id": gid, "label": label, "value": val, "se": se, "n": n, "threshold": thr, "op": op,
                     "pass": bool(ok), "status": "PASS" if ok else ("MISSING" if n == 0 else "FAIL")})
    return rows


def run_gate(model_path, out=None, quick=False, procs=2, data_root=None, parts=("indist", "ood", "towns", "tde", "sumo"),
             ego_policy=None, update=False):
    """ego_policy ("ppo:PATH", "sac:PATH"; the TorchDriveEnv part only): that
    policy drives the ego of every TorchDriveEnv episode (ood.load_ego_policy)
    while `model_path` drives the traffic, on the same starts and seeds as
    the model's own row: an RL agent's row beside Control-ITRA's.
    update: `out` already holds this model's gate.json; run `parts` again and
    keep the others from it (e.g. a changed SUMO part without the 8 minutes of
    the rest)."""
    if ego_policy and set(parts) != {"tde"}:
        raise ValueError("an ego policy is evaluated on the TorchDriveEnv part alone: --parts tde")
    t_start = time.time()
    model_path = Path(model_path).resolve()
    out = Path(out) if out else default_out(model_path)
    out.mkdir(parents=True, exist_ok=True)
    sizes = SIZES["quick" if quick else "full"]
    lib = capi.Citra()
    model = lib.load_model(model_path)
    meta = {"path": str(model_path.relative_to(ONNX.parent)) if model_path.is_relative_to(ONNX.parent) else str(model_path),
            "sha256": _sha256(model_path), "bytes": model_path.stat().st_size, "variant": model.variant,
            "library_version": lib.version()}
    del model
    old = None
    if update:
        old = json.loads((out / "gate.json").read_text())
        if old["model"]["sha256"] != meta["sha256"] or bool(old["quick"]) != bool(quick):
            raise ValueError(f"{out / 'gate.json'} is another model's or another size's report: nothing to update")
    specs, lists, dataset = [], None, None
    ood_lists = None
    if "indist" in parts or "ood" in parts:
        from citra_data.loader import DEFAULT_ROOT
        root = Path(data_root or DEFAULT_ROOT).resolve()
    if "ood" in parts:
        ood_lists = indist_lists(root, sizes["indist_max_segments"], split="ood")
        specs += _indist_jobs(model_path, root, ood_lists, sizes["indist_samples"], part="ood")
    if "indist" in parts:
        mf = root / "manifest.json"
        if not mf.exists():
            raise FileNotFoundError(f"{mf} not found: the in-distribution gate needs the dataset "
                                    "(onnx/scripts/make_dataset.py), or leave the part out")
        lists = indist_lists(root, sizes["indist_max_segments"])
        from citra_data.loader import manifest_content_hash
        dataset = {"root": str(root), "manifest_sha256": _sha256(mf), "content_sha256_16": manifest_content_hash(root),
                   "segments_8s": len(lists[80]),
                   "segments_4s": len(lists[40])}
        specs += _indist_jobs(model_path, root, lists, sizes["indist_samples"])
    if "towns" in parts:
        for t in towns.TOWNS:
            towns.town_files(t)            # fetch and extract once, before the workers start
        specs += _towns_jobs(model_path, sizes)
    if "tde" in parts:
        whl = ood.fetch_wheel()
        for t in set(ood.load_cases(whl)["locations"]):
            towns.town_files(t)
        specs += _tde_jobs(model_path, sizes, whl, ego_policy)
    specs.sort(key=lambda s: -s["cost"])         # longest first (cost: estimated seconds): the pool ends together
    log(f"gate: {len(specs)} jobs on {procs} process(es), {'quick' if quick else 'full'} sizes, model {meta['path']}")
    results = {"indist": [], "ood": [], "towns": [], "tde": []}
    part_cpu = {"indist": 0.0, "ood": 0.0, "towns": 0.0, "tde": 0.0}
    done = 0
    for r in _pool(specs, procs):
        results[r["part"]].append(r)
        part_cpu[r["part"]] += r["cpu_s"]
        done += 1
        if done % 10 == 0 or done == len(specs):
            log(f"  {done}/{len(specs)} jobs done")
    indist_s = _summarise_indist(results["indist"], lists) if results["indist"] else None
    ood_s = _summarise_indist(results["ood"], ood_lists) if results["ood"] else None
    towns_s = _summarise_towns(results["towns"]) if results["towns"] else None
    tde_s = _summarise_tde(results["tde"]) if results["tde"] else None
    sumo_s = None
    if "sumo" in parts:
        t0 = time.time()
        sumo_s = run_sumo(model_path, out, seeds=SUMO_SEEDS[:2] if quick else SUMO_SEEDS)
        sumo_s["wall_s"] = round(time.time() - t0, 1)
        log(f"  sumo: {sumo_s}")
    if old:
        indist_s, ood_s, towns_s, tde_s, sumo_s = (new if new is not None else old.get(k) for k, new in
                                                   [("indist", indist_s), ("ood_split", ood_s), ("towns", towns_s),
                                                    ("tde", tde_s), ("sumo", sumo_s)])
        dataset = dataset or old.get("dataset")
    gates = judge(gate_values(indist_s, towns_s, tde_s, sumo_s))
    ru_self, ru_kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = ru_self.ru_utime + ru_self.ru_stime + ru_kids.ru_utime + ru_kids.ru_stime
    report = {
        "model": meta, "ego_policy": ego_policy, "quick": bool(quick), "processes": procs, "seed": SEED, "sizes": sizes,
        "latent_scale": capi.latent_scale(),
        "pass": all(g["pass"] for g in gates), "gates": gates,
        "timing": {"wall_s": round(time.time() - t_start, 1), "cpu_s": round(cpu, 1),
                   "cpu_s_by_part": {k: round(v, 1) for k, v in part_cpu.items()}},
        "environment": {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
                        "date": time.strftime("%Y-%m-%d %H:%M:%S")},
        "dataset": dataset, "indist": indist_s, "ood_split": ood_s, "towns": towns_s, "tde": tde_s, "sumo": sumo_s,
        "setup": {"episode_steps": STEPS, "target_speed": TARGET_SPEED, "body": BODY, "standing_path_m": STANDING_PATH_M,
                  "torchdrivesim": towns.TDS_VERSION, "torchdriveenv": ood.TDE_VERSION, "towns": list(towns.TOWNS),
                  },
    }
    if old:
        report["updated_parts"] = sorted(set(parts) | set(old.get("updated_parts", [])))
        report["timing"] = dict(old["timing"], **{"update_wall_s": report["timing"]["wall_s"]})
    _write_json(out / "gate.json", report)
    lists_obj = {"indist_segments": {f"{H // 10}s": [list(r) for r in v] for H, v in (lists or {}).items()},
                 "ood_split_segments": {f"{H // 10}s": [list(r) for r in v] for H, v in (ood_lists or {}).items()},
                 "town_starts": {f"{r['town']}|{r['kind']}|{e['index']}": e["starts"] for r in results["towns"]
                                 for e in r["episodes"]}}
    if old and (out / "lists.json").exists():
        # an update keeps the earlier run's lists of the parts it did not run again
        kept = json.loads((out / "lists.json").read_text())
        lists_obj = {k: v or kept.get(k, {}) for k, v in lists_obj.items()}
    _write_json(out / "lists.json", lists_obj)
    (out / "gate.md").write_text(markdown(report))
    return report


def _finite(o):
    """NaN (a part not run, an empty selection) as null: strict JSON."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def _write_json(path, obj):
    import re
    text = json.dumps(_finite(json.loads(json.dumps(obj, default=_jsonable))), indent=1, allow_nan=False)
    text = re.sub(r"\[\s*([^\[\]{}]*?)\s*\]", lambda m: "[" + re.sub(r"\s*\n\s*", " ", m.group(1)) + "]", text)
    path.write_text(text + "\n")


def _jsonable(o):
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def _f(v, nd=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{nd}f}"


def gate_lines(report):
    """The printed gate table (also the head of gate.md)."""
    w = max(len(g["label"]) for g in report["gates"])
    lines = [f"{'gate':<{w}}  {'value':>7}  {'± SE':>7}  {'threshold':>10}  {'n':>6}  result"]
    for g in report["gates"]:
        lines.append(f"{g['label']:<{w}}  {_f(g['value']):>7}  {_f(g['se']):>7}  {g['op'] + ' ' + str(g['threshold']):>10}  "
                     f"{g['n']:>6}  {g['status']}")
    lines.append(f"overall: {'PASS' if report['pass'] else 'FAIL'}")
    return lines


def markdown(report):
    m = report["model"]
    t = report["timing"]
    ego = (f"; **ego driven by {report['ego_policy']}** (the model drives the traffic)"
           if report.get("ego_policy") else "")
    md = [f"# Gate: {m['path']}{ego}", "",
          f"Model sha256 {m['sha256'][:16]}…, variant {m['variant']}, libcitra {m['library_version']}; "
          f"{'QUICK (smoke sizes, not a gate result)' if report['quick'] else 'full sizes'}; "
          f"{t['wall_s']:.0f} s wall, {t['cpu_s']:.0f} s CPU on {report['processes']} process(es) "
          f"({report['environment']['date']}). Overall: **{'PASS' if report['pass'] else 'FAIL'}**.", "",
          "| Gate | Value | ± SE | Threshold | n | Result |", "|---|---:|---:|---:|---:|---|"]
    for g in report["gates"]:
        md.append(f"| {g['label']} | {_f(g['value'])} | {_f(g['se'])} | {g['op']} {g['threshold']} | {g['n']} | {g['status']} |")
    ts = report.get("towns")
    if ts:
        md += ["", "Unseen towns per town (model / pure-pursuit floor / for 1 car, the floor that obeys lights; "
               "rates of cars, red lights per car, waypoints as the fraction of the 4 reached, and as a share of those "
               "the light-obeying floor reaches (the gate); SE over episodes, for 50-car scenes over scenes):", "",
               "| Town | Setting | Episodes | Cars | Off-road | Collision | Red lights/car | Waypoints | Standing "
               "| Waypoints of lawful |",
               "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for kind, label in [("single", "1 car"), ("multi", f"{report['sizes']['cars_per_scene']} cars")]:
            rows = dict(ts[kind]["towns"])
            rows["all (towns equal)"] = ts[kind]["all"]
            for town, r in rows.items():
                def cell(k, r=r):
                    if not (r["model"].get(k) == r["model"].get(k)):    # nan: not measured in this setting
                        return "-"
                    out = f"{_f(r['model'][k], 2)} ± {_f(r['model'][k + '_se'], 2)} / {_f(r['pure_pursuit'][k], 2)}"
                    return out + (f" / {_f(r['lawful'][k], 2)}" if "lawful" in r else "")
                md.append(f"| {town} | {label} | {r['episodes']} | {r['cars']} | " + " | ".join(cell(k) for k in CAR_METRICS) + " |")
    for key_, title in [("indist", "In distribution (validation split, moving egos"),
                        ("ood_split", "Held-out locations (the dataset's ood split: CARLA Town01/03/07/10HD nets and two "
                                      "real sites; moving egos; reported, not gated")]:
        ind = report.get(key_)
        if not ind:
            continue
        md += ["", f"{title}; dataset {_dataset_id(report['dataset'])}):", "",
               "| Rollout | Segments | Off-road | Collision | Coll. (sync) | WP reach | TS reach | ADE |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for key, label in [("model|-|8s", "model, 8 s, no condition"), ("model|W/TS|4s", "model, 4 s, W/TS"),
                           ("data|-|8s", "recordings replayed, 8 s")]:
            r = ind[key]
            md.append(f"| {label} | {r['segments']} | " + " | ".join(_f(r.get(k), 3) for k in
                      ["off_road_rate", "collision_rate", "collision_sync_rate", "waypoint_reach_rate",
                       "target_speed_reach_rate", "ADE"]) + " |")
    td = report.get("tde")
    if td:
        md += ["", "TorchDriveEnv's validation cases on torchdrivesim's Lanelet2 maps, condition W "
               "(gated over episodes whose start is on road; all starts beside):", "",
               "| Mode | Episodes | Starts off road | Agents | Collision | Off-road | Light viol. | Avg. WPs | Avg. ep. length | all starts: off-road / WPs / collision |",
               "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for name in ["single", "multi"]:
            r = td[name]
            s, a = r["on_road_starts"], r["all_starts"]
            md.append(f"| {name} | {s.get('episodes', 0)} of {r['episodes']} | {r['starts_off_road']} of {r['inits']} | "
                      f"{_f(r['agents_mean'], 1)} | " + " | ".join(_f(s.get(k), 3) for k in
                      ["collision_rate", "off_road_rate", "traffic_light_violation_rate", "avg_waypoints", "avg_episode_length"])
                      + f" | {_f(a.get('off_road_rate'))} / {_f(a.get('avg_waypoints'))} / {_f(a.get('collision_rate'))} |")
    su = report.get("sumo")
    if su:
        seeds = su.get("seeds", [1])
        md += ["", "SUMO co-simulation (`make test-sumo`: 3x3 signalised grid, 60 trips, up to 300 s, share 0.5, "
               f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}; SUMO's own statistics with junction "
               "collisions on, contacts only (--collision.mingap-factor 0); the gate takes the mean per run):", "",
               "| seed | control-itra cars | SUMO cars | reached route end | abandoned | red lights run | citra collision events "
               "| SUMO collisions | SUMO emergency braking | SUMO teleports |",
               "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in su.get("runs", []) + [dict(su, seed="mean" if len(seeds) > 1 else seeds[0])]:
            md.append(f"| {r['seed']} | {r['citra_vehicles']:.1f} | {r['sumo_vehicles']:.1f} | {r['reached_end']:.1f} "
                      f"({_f(r['route_end_fraction'], 2)}) | {r['abandoned']:.1f} | {r['red_lights']:.1f} "
                      f"| {r['citra_collision_events']:.1f} | {r['sumo_collisions']:.1f} | {r['sumo_emergency_braking']:.1f} "
                      f"| {r['sumo_teleports']:.1f} |")
    md += ["", "Command: `onnx/scripts/evaluate.py gate --model " + m["path"] + ("" if not report["quick"] else " --quick")
           + f" --jobs {report['processes']}`; definitions in onnx/citra_eval/gate.py."]
    return "\n".join(md) + "\n"


def compare_markdown(paths) -> str:
    """One table of every gate for several gate.json files (the first is the
    reference): value +- SE per model and which model is better per gate.
    The runs share their lists and seeds (common random numbers), so the
    differences are less noisy than the SEs suggest."""
    reps = [json.loads(Path(p).read_text()) for p in paths]
    names = [r["model"]["path"] for r in reps]
    md = ["| gate | threshold | " + " | ".join(names) + " | better than the first |",
          "|---|---:|" + "---:|" * len(names) + "---|"]
    for k, (gid, label, thr, op) in enumerate(GATES):
        cells, vals = [], []
        for r in reps:
            g = next((g for g in r["gates"] if g["id"] == gid), None)
            if g is None or g["n"] == 0:
                cells.append("n/a")
                vals.append(None)
                continue
            if g.get("label", label) != label:   # measured by an earlier definition (e.g. SUMO's minGap collisions)
                cells.append(f"{_f(g['value'], 3)} (earlier definition: not compared)")
                vals.append(None)
                continue
            se = "" if g["se"] is None or math.isnan(g["se"]) else f" ± {_f(g['se'], 3)}"
            cells.append(f"{_f(g['value'], 3)}{se} {'PASS' if g['pass'] else 'FAIL'}")
            vals.append(g["value"])
        better = []
        for name, v in zip(names[1:], vals[1:]):
            if v is not None and vals[0] is not None and v != vals[0]:
                better.append(f"{name}: {'yes' if (v < vals[0]) == (op == '<=') else 'no'}")
        md.append(f"| {label} | {op} {thr} | " + " | ".join(cells) + f" | {'; '.join(better)} |")
    return "\n".join(md) + "\n"
