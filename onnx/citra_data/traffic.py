"""SUMO traffic: sampled vehicle/driver types, random trips, a 10 Hz run with
FCD (parquet), traffic-light switch and collision outputs, parsed into
RunTracks in the conventions of conventions.py."""
from __future__ import annotations

import math
import os
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .conventions import (BUS, CAR, DT, MOTORCYCLE, TRUCK, VAN, default_lr, fcd_to_centre,
                          sumo_tl_states)
from .maps import light_table, sumo_bin, sumo_home
from .tracks import RunTracks, build_run, flag_collisions, flag_jumps

CLASS_MIX = {CAR: 0.74, VAN: 0.10, TRUCK: 0.07, BUS: 0.03, MOTORCYCLE: 0.06}
VCLASS = {CAR: "passenger", VAN: "delivery", TRUCK: "truck", BUS: "bus", MOTORCYCLE: "motorcycle"}
CF_MODELS = (("Krauss", 0.4), ("IDM", 0.3), ("EIDM", 0.3))


def _tn(rng, mean, sd, lo, hi):
    return float(np.clip(rng.normal(mean, sd), lo, hi))


def sample_vtypes(rng: np.random.Generator, n_types: int = 48) -> list[dict]:
    """Vehicle types with realistic sizes per class and driver parameters
    drawn from distributions. Each type is a dict of SUMO vType attributes
    plus our 'cls'."""
    classes = list(CLASS_MIX)
    p = np.array([CLASS_MIX[c] for c in classes])
    # at least one type per class, the rest proportional to the mix
    counts = {c: 1 for c in classes}
    for c in rng.choice(classes, size=n_types - len(classes), p=p):
        counts[int(c)] += 1
    types = []
    for c in classes:
        for k in range(counts[c]):
            cf = CF_MODELS[rng.choice(len(CF_MODELS), p=[m[1] for m in CF_MODELS])][0]
            if c == CAR:
                L, W = _tn(rng, 4.55, 0.35, 3.6, 5.4), _tn(rng, 1.82, 0.08, 1.6, 2.05)
                acc, dec, vmax = rng.uniform(1.8, 3.5), rng.uniform(3.5, 5.5), 50.0
            elif c == VAN:
                L, W = _tn(rng, 5.4, 0.5, 4.6, 7.0), _tn(rng, 2.0, 0.07, 1.85, 2.2)
                acc, dec, vmax = rng.uniform(1.5, 2.8), rng.uniform(3.5, 5.0), 42.0
            elif c == TRUCK:
                L = _tn(rng, 9.0, 1.4, 7.0, 12.0) if rng.random() < 0.6 else _tn(rng, 16.5, 0.6, 15.0, 18.75)
                W, acc, dec, vmax = 2.5, rng.uniform(0.8, 1.5), rng.uniform(3.0, 4.5), 25.0
            elif c == BUS:
                L = _tn(rng, 12.0, 0.3, 10.5, 13.0) if rng.random() < 0.7 else _tn(rng, 18.0, 0.3, 17.0, 18.75)
                W, acc, dec, vmax = 2.55, rng.uniform(0.9, 1.5), rng.uniform(3.0, 4.5), 25.0
            else:
                L, W = _tn(rng, 2.1, 0.15, 1.7, 2.5), _tn(rng, 0.8, 0.06, 0.65, 1.0)
                acc, dec, vmax = rng.uniform(2.5, 5.0), rng.uniform(4.0, 7.0), 50.0
            sf = _tn(rng, 1.05 if c in (CAR, VAN, MOTORCYCLE) else 0.95, 0.12, 0.75, 1.45)
            t = dict(id=f"t{len(types)}", cls=c, vClass=VCLASS[c], length=round(L, 2), width=round(W, 2),
                     height=1.5, minGap=round(rng.uniform(1.5, 3.0), 2), accel=round(acc, 2),
                     decel=round(dec, 2), emergencyDecel=round(max(dec + 2.0, 7.0 if c in (TRUCK, BUS) else 9.0), 2),
                     maxSpeed=vmax, carFollowModel=cf, sigma=round(rng.uniform(0.05, 0.7), 3),
                     tau=round(rng.uniform(0.6, 1.8), 3), speedFactor=round(sf, 3), speedDev=0.05,
                     impatience=round(rng.uniform(0.0, 1.0), 3),
                     lcStrategic=round(rng.uniform(0.5, 2.0), 2), lcCooperative=round(rng.uniform(0.4, 1.0), 2),
                     lcSpeedGain=round(rng.uniform(0.3, 3.0), 2), lcAssertive=round(rng.uniform(0.8, 2.5), 2),
                     jmTimegapMinor=round(rng.uniform(0.5, 1.5), 2))
            if cf == "IDM":
                t["delta"] = round(rng.uniform(3.5, 4.5), 2)
            types.append(t)
    for t in types:
        t["probability"] = round(CLASS_MIX[t["cls"]] / counts[t["cls"]], 6)
    return types


def write_vtypes(types, path: Path) -> None:
    with open(path, "w") as f:
        f.write('<additional>\n  <vTypeDistribution id="mix">\n')
        for t in types:
            attrs = " ".join(f'{k}="{v}"' for k, v in t.items() if k != "cls")
            f.write(f"    <vType {attrs}/>\n")
        f.write("  </vTypeDistribution>\n</additional>\n")


@dataclass
class RunConfig:
    location: str
    net: Path
    seed: int
    warmup: float          # s simulated before recording
    duration: float        # s recorded
    rates: list            # insertion rates (veh/s), one per equal time phase
    fringe_factor: str = "5"
    min_distance: float = 50.0
    # Stopped cars in the lane (issue 10: no run of v1 has a car standing in
    # a lane for any reason but a light or a queue). A share of the trips
    # halts once, on the rightmost passenger lane of its last edge, for a
    # time drawn from stop_seconds; the cars behind queue or change lanes
    # around it. Those cars are never egos (their halt has no visible cause).
    stop_share: float = 0.0
    stop_seconds: tuple = (10.0, 60.0)


def run_sumo(cfg: RunConfig, work: Path, keep_files: bool = False):
    """Generate trips, run SUMO at 10 Hz, parse outputs. Returns (RunTracks, info)."""
    work.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    types = sample_vtypes(rng)
    tdict = {t["id"]: t for t in types}
    write_vtypes(types, work / "vtypes.add.xml")
    end = cfg.warmup + cfg.duration
    env = dict(os.environ, SUMO_HOME=str(sumo_home()))
    periods = [f"{1.0 / max(r, 1e-3):.4f}" for r in cfg.rates]
    cmd = ["python3" if not os.environ.get("VIRTUAL_ENV") else os.path.join(os.environ["VIRTUAL_ENV"], "bin", "python"),
           str(sumo_home() / "tools" / "randomTrips.py"), "-n", str(cfg.net), "-o", str(work / "trips.xml"),
           "-b", "0", "-e", f"{end:.1f}", "-p", *periods, "--seed", str(cfg.seed), "--random-depart",
           "--fringe-factor", cfg.fringe_factor, "--min-distance", f"{cfg.min_distance}",
           "--edge-permission", "passenger", "--allow-fringe.min-length", "20",
           "--trip-attributes", 'type="mix" departLane="best" departSpeed="max"']
    import sys
    cmd[0] = sys.executable
    # cwd=work: randomTrips also writes a routes.rou.xml into its working directory
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, cwd=work)
    if r.returncode != 0 or not (work / "trips.xml").exists():
        raise RuntimeError(f"randomTrips failed: {r.stderr[-1500:]}")
    stopping = add_stops(work / "trips.xml", cfg.net, rng, cfg.stop_share, cfg.stop_seconds) if cfg.stop_share > 0 else set()
    ids, pos, tl_of, link_of = light_table(cfg.net)
    tls = sorted(set(tl_of))
    with open(work / "tls.add.xml", "w") as f:
        f.write("<additional>\n")
        for t in tls:
            f.write(f'  <timedEvent type="SaveTLSSwitchStates" source="{t}" dest="tls.xml"/>\n')
        f.write("</additional>\n")
    adds = f"{work / 'vtypes.add.xml'},{work / 'tls.add.xml'}"
    sumo_cmd = [sumo_bin("sumo"), "-n", str(cfg.net), "-r", str(work / "trips.xml"), "-a", adds,
                "--step-length", f"{DT}", "--begin", "0", "--end", f"{end:.1f}", "--seed", str(cfg.seed),
                "--fcd-output", str(work / "fcd.parquet"), "--fcd-output.attributes", "x,y,angle,speed,type",
                "--device.fcd.begin", f"{cfg.warmup:.1f}",
                "--lanechange.duration", "3", "--collision-output", str(work / "collisions.xml"),
                "--collision.action", "warn", "--collision.check-junctions", "true",
                "--time-to-teleport", "120", "--ignore-route-errors", "true", "--no-step-log", "true",
                "--no-warnings", "true", "--statistic-output", str(work / "stats.xml"),
                "--default.carfollowmodel", "Krauss", "--threads", "1"]
    r = subprocess.run(sumo_cmd, capture_output=True, text=True, env=env, cwd=work, timeout=3000)
    if r.returncode != 0:
        raise RuntimeError(f"sumo failed: {r.stderr[-1500:]}")
    run, info = parse_outputs(work, cfg, tdict, ids, pos, tl_of, link_of)
    run.never_ego = np.isin(run.agent_ids, sorted(stopping))
    info["stopping_vehicles"] = int(run.never_ego.sum())
    if not keep_files:
        for f in ("fcd.parquet", "trips.xml", "tls.xml"):
            try:
                (work / f).unlink()
            except FileNotFoundError:
                pass
    return run, info


def stop_lanes(net: Path) -> dict:
    """Edge id -> (lane id, length) of its rightmost lane that passenger cars
    may use, for every normal edge of at least 20 m."""
    out = {}
    for ev, el in ET.iterparse(str(net), events=("end",)):
        if el.tag != "edge":
            continue
        if el.get("function") is None:
            for ln in el.findall("lane"):      # lanes are listed right to left
                allow, disallow = ln.get("allow"), ln.get("disallow")
                ok = ("passenger" in allow.split()) if allow else not (disallow and "passenger" in disallow.split())
                length = float(ln.get("length", "0"))
                if ok and length >= 20.0:
                    out[el.get("id")] = (ln.get("id"), length)
                    break
        el.clear()
    return out


def add_stops(trips: Path, net: Path, rng: np.random.Generator, share: float, seconds=(10.0, 60.0)) -> set:
    """Give `share` of the trips in `trips` (randomTrips output) one halt in
    the lane on their destination edge (not parking: the car stays in the
    lane). Rewrites the file; returns the ids of the trips that halt."""
    lanes = stop_lanes(net)
    tree = ET.parse(trips)
    chosen = set()
    for trip in tree.getroot().iter("trip"):
        # one draw per trip in file order, whether or not its edge qualifies, so the choice is reproducible
        u, frac, dur = rng.random(), rng.uniform(0.3, 0.8), rng.uniform(*seconds)
        lane = lanes.get(trip.get("to"))
        if u >= share or lane is None:
            continue
        ET.SubElement(trip, "stop", {"lane": lane[0], "endPos": f"{frac * lane[1]:.1f}", "duration": f"{dur:.1f}",
                                     "parking": "false", "friendlyPos": "true"})
        chosen.add(trip.get("id"))
    tree.write(trips)
    return chosen


def parse_outputs(work: Path, cfg: RunConfig, tdict, ids, pos, tl_of, link_of):
    import pyarrow.parquet as pq
    cols = ["timestep_time", "vehicle_id", "vehicle_x", "vehicle_y", "vehicle_angle", "vehicle_type", "vehicle_speed"]
    schema = pq.read_schema(work / "fcd.parquet")
    if not all(c in schema.names for c in cols):
        raise RuntimeError("no vehicle was simulated (empty FCD)")
    tab = pq.read_table(work / "fcd.parquet", columns=cols)
    # timesteps without vehicles appear as rows with null vehicle fields
    tab = tab.filter(tab.column("vehicle_id").is_valid())
    t = tab.column("timestep_time").to_numpy()
    frame = np.rint((t - cfg.warmup) / DT).astype(np.int64)
    sel = (frame >= 0) & (frame < int(round(cfg.duration / DT)))
    vid = np.asarray(tab.column("vehicle_id").to_numpy(zero_copy_only=False)).astype(str)[sel]
    vtype = np.asarray(tab.column("vehicle_type").to_numpy(zero_copy_only=False)).astype(str)[sel]
    frame = frame[sel]
    tnames, tinv = np.unique(vtype, return_inverse=True)
    lens = np.array([tdict[n]["length"] for n in tnames])[tinv]
    cx, cy, hd = fcd_to_centre(tab.column("vehicle_x").to_numpy()[sel], tab.column("vehicle_y").to_numpy()[sel],
                               tab.column("vehicle_angle").to_numpy()[sel], lens)
    spd = tab.column("vehicle_speed").to_numpy()[sel]
    # per-vehicle info (a vehicle keeps its type)
    uv, first = np.unique(vid, return_index=True)
    info = {}
    for v, i in zip(uv, first):
        tt = tdict[vtype[i]]
        info[v] = (tt["cls"], tt["length"], tt["width"], float(default_lr(tt["length"], tt["cls"])))
    T = int(round(cfg.duration / DT))
    # lights
    L = len(ids)
    light_states = np.zeros((T, L), dtype=np.int8)
    if L and (work / "tls.xml").exists():
        col = {}
        for n, (tl, li) in enumerate(zip(tl_of, link_of)):
            col.setdefault(tl, []).append((n, li))
        events = []
        for ev, el in ET.iterparse(str(work / "tls.xml"), events=("end",)):
            if el.tag == "tlsState":
                events.append((float(el.get("time")), el.get("id"), el.get("state")))
                el.clear()
        events.sort(key=lambda e: e[0])
        for tm, tl, st in events:
            if tl not in col:
                continue
            f0 = max(int(round((tm - cfg.warmup) / DT)), 0)
            if f0 >= T:
                continue
            codes = sumo_tl_states(st)
            for n, li in col[tl]:
                if li < len(codes):
                    light_states[f0:, n] = codes[li]
    run = build_run(vid, frame, cx, cy, hd, spd, info, num_frames=T, light_ids=ids,
                    light_states=light_states, light_pos=pos, time0=cfg.warmup)
    flag_jumps(run)
    coll = []
    cpath = work / "collisions.xml"
    if cpath.exists() and cpath.stat().st_size > 0:
        try:
            for ev, el in ET.iterparse(str(cpath), events=("end",)):
                if el.tag == "collision":
                    f = int(round((float(el.get("time")) - cfg.warmup) / DT))
                    coll.append((max(f, 0), el.get("collider"), el.get("victim")))
        except ET.ParseError:
            pass
    flag_collisions(run, coll)
    stats = {}
    spath = work / "stats.xml"
    if spath.exists():
        try:
            root = ET.parse(spath).getroot()
            tp = root.find("teleports")
            vh = root.find("vehicles")
            stats = {"teleports": int(tp.get("total")) if tp is not None else None,
                     "vehicles_loaded": int(vh.get("loaded")) if vh is not None else None,
                     "vehicles_inserted": int(vh.get("inserted")) if vh is not None else None}
        except ET.ParseError:
            pass
    info_out = {"collisions": len(coll), "vehicles_recorded": int(len(uv)), "rows": int(len(frame)),
                "vtypes": len(tdict), **stats}
    return run, info_out
