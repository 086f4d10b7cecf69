"""Out-of-domain evaluation on TorchDriveEnv's five validation cases
(the paper's Tables 3, 4 and 5), through libcitra on our CARLA nets or on
torchdrivesim's Lanelet2 maps (below).

Source of the cases: `torchdriveenv==0.1.1` from PyPI, downloaded at run time
with `pip download --no-deps` into a cache folder ignored by git
($CITRA_TDE_CACHE, default towns.cache_dir(): onnx/datasets/_cache); `data/validation_cases.yml` and
`resources/background_traffic/*.json` are read from the wheel (zip), never
copied into the repo.

Map: `onnx/datasets/v2/maps/carla_Town{01,03,07}.net.xml` (OpenDRIVE frame),
so every CARLA coordinate from the wheel is mirrored: y -> -y,
heading -> -heading (frames.py). Lights: the net's own tlLogic programs run
from t = 0 (citra_scene_run_light_programs).

An initialisation follows TorchDriveEnv's WaypointSuiteEnv.reset: the ego
starts at p0 + u (p1 - p0), u ~ U(0, 1) between the first two waypoints,
speed ~ U(0, 10) m/s, heading = the lane direction there (our net's lane
closest to the start point among those aligned with p1 - p0) + N(0, 0.1).
Deviation: the start point is projected onto that lane's centre line (it
moves by at most ~1 m; without it up to 8 of 20 case-0 starts were off road
in our net, whose Town07 lanes are narrower than the CARLA mesh). Snapshot
traffic is projected onto its own lane the same way.
Ego body: length U(4.8, 5.5), width U(1.8, 2.2) (TorchDriveEnv's ego_only
sizes), rear axle 0.38 L behind the centre (our data's convention).

Single-agent: the ego alone (TorchDriveEnv's ego_only). Multi-agent: the
case's scenario agents (the parked car of case 1 is host-replayed from the
car sequence, as TorchDriveEnv replays it) plus traffic from one of the
wheel's background snapshots of that town (seeded choice), keeping
snapshot agents within `traffic_radius` m of the ego's route (the waypoint
polyline) and dropping those within 10 m of the ego or a scenario agent, or
off road / overlapping another agent at the start in our net. All traffic
is driven by our model, unconditioned (in place of the commercial service
the paper used).

Episode: 200 steps (20 s), ends at the first ego infraction (collision,
off-road, red light, the library's own checks). TorchDriveEnv's waypoint
bookkeeping (3 m, first target index 1) and reward (metrics.TDEReward); in
the W condition the library is given the remaining waypoints each time one
is reached (so the shown waypoint is TorchDriveEnv's current one).

On torchdrivesim's own Lanelet2 maps (`maps="lanelet2"`, towns.py: the
wheel's `carla_TownXX.osm`, loaded left-handed with origin 0,0, so CARLA
coordinates are mirrored exactly as for our nets), the initialisation is
TorchDriveEnv's without our deviations (`make_init_lanelet2`):
- the ego starts at p0 + u (p1 - p0), NOT projected onto a lane (the start
  check counts the starts that are off road); heading = the direction of
  the lanelet centre line there + N(0, 0.1) (TorchDriveEnv takes the first
  lanelet within 1 m that lanelet2 returns; we take, among centre lines
  within 3 m, the one best aligned with p1 - p0, since lanelet2's order of
  overlapping junction lanelets is arbitrary);
- ego body: single-agent length U(4.8, 5.5), width U(1.8, 2.2), rear axle
  offset U(0.82, 0.97) (TorchDriveEnv's ego_only); multi-agent the first
  snapshot agent's attributes (TorchDriveEnv copies them to the ego);
  scenario agents keep their own rear axle offsets;
- traffic as TorchDriveEnv builds it: the snapshot's agents farther than
  100 m from the ego stay; TorchDriveEnv then asks the commercial service to
  initialise max(95 - kept, density) agents around the ego (within 120 m,
  conditioned on the kept ones there). In its place we spawn that many cars
  on lane centre lines within 120 m of the ego (towns.spawn_cars: >= 10 m
  from every other car, speed U(0, 8) m/s). All traffic is driven by our
  model, unconditioned;
- lights: torchdrivesim's controller (towns.LightProgram: the library's
  citra_map_load_light_programs, a random initial phase per state machine
  as torchdrivesim's reset), set every step with citra_scene_set_light_states.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

from . import capi, towns
from .frames import carla_to_net_state, carla_to_net_xy, wrap
from .metrics import TDEReward, box_corners, boxes_overlap, mean_and_se

TDE_VERSION = "0.1.1"
# The paper's names, matched to the wheel's cases by their content (the wheel
# does not name them): 0 Town07 junction with two crossing agents, 1 Town07
# with a parked car (replayed), 2 Town03 two agents driving head-on at the ego,
# 3 Town03 the central roundabout, 4 Town01 signalised junctions.
CASE_NAMES = ["Three-Way", "Parked-Car", "Chicken", "Roundabout", "Traffic-Lights"]
EPISODE_STEPS = 200
TARGET_SPEEDS_KMH = [0, 20, 35, 55, 70, 90, 110]


def cache_dir() -> Path:
    return Path(os.environ.get("CITRA_TDE_CACHE", towns.cache_dir()))


def fetch_wheel() -> Path:
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    whl = d / f"torchdriveenv-{TDE_VERSION}-py3-none-any.whl"
    if not whl.exists():
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "-q", f"torchdriveenv=={TDE_VERSION}",
                        "-d", str(d)], check=True)
    return whl


def load_cases(whl: Path | None = None) -> dict:
    import yaml
    whl = whl or fetch_wheel()
    with zipfile.ZipFile(whl) as z:
        cases = yaml.safe_load(z.read("torchdriveenv/data/validation_cases.yml"))
        bg = {}
        for n in z.namelist():
            if n.startswith("torchdriveenv/resources/background_traffic/") and n.endswith(".json"):
                bg[Path(n).name] = json.loads(z.read(n))
    cases["background_traffic"] = bg
    return cases


class LaneIndex:
    """Lane centre-line segments of a SUMO net (for the lane direction at a point)."""

    def __init__(self, net_path):
        a, b = [], []
        for lane in ET.parse(net_path).getroot().iter("lane"):
            pts = np.array([[float(v) for v in p.split(",")[:2]] for p in lane.get("shape").split()])
            if len(pts) >= 2:
                a.append(pts[:-1])
                b.append(pts[1:])
        self.a, self.b = np.concatenate(a), np.concatenate(b)
        d = self.b - self.a
        self.len = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        self.dir = d / self.len[:, None]

    def distance(self, p):
        p = np.asarray(p, dtype=np.float64)
        t = np.clip(((p - self.a) * self.dir).sum(1), 0, self.len)
        q = self.a + self.dir * t[:, None]
        return np.linalg.norm(q - p, axis=1)

    def direction(self, p, hint=None, radius=2.5) -> float:
        return self.project(p, hint, radius)[1]

    def project(self, p, hint=None, radius=2.5):
        """(closest point on the chosen lane's centre line, its direction):
        among lane segments within `radius` the one best aligned with `hint`."""
        p = np.asarray(p, dtype=np.float64)
        dist = self.distance(p)
        cand = np.nonzero(dist <= radius)[0]
        if len(cand) == 0:
            cand = np.array([int(np.argmin(dist))])
        if hint is not None:
            h = np.asarray(hint, dtype=np.float64)
            h = h / max(np.linalg.norm(h), 1e-9)
            score = self.dir[cand] @ h - 0.05 * dist[cand]
            k = cand[int(np.argmax(score))]
        else:
            k = cand[int(np.argmin(dist[cand]))]
        t = float(np.clip((p - self.a[k]) @ self.dir[k], 0, self.len[k]))
        return self.a[k] + self.dir[k] * t, float(math.atan2(self.dir[k, 1], self.dir[k, 0]))


def _route_distance(p, route):
    """Distance of points p [n, 2] to the polyline route [m, 2]."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    a, b = route[:-1], route[1:]
    d = b - a
    L = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    u = d / L[:, None]
    t = np.clip(((p[:, None] - a[None]) * u[None]).sum(-1), 0, L[None])
    q = a[None] + u[None] * t[..., None]
    return np.linalg.norm(q - p[:, None], axis=-1).min(axis=1)


def make_init(cases, case: int, init: int, multi: bool, lanes: LaneIndex, traffic_radius=35.0, seed=0):
    """One initialisation (net frame). Returns a dict with the ego, route
    waypoints, and other agents [(body, state, mode, replay_states or None)]."""
    rng = np.random.default_rng([seed, case, init, int(multi)])
    wps_carla = np.asarray(cases["waypoint_suite"][case], dtype=np.float64)
    wps = carla_to_net_xy(wps_carla)
    p0, p1 = wps[0], wps[1]
    u = rng.random()
    start, lane_dir = lanes.project(p0 + u * (p1 - p0), hint=p1 - p0)
    speed = rng.random() * 10.0
    heading = float(wrap(lane_dir + rng.normal(0, 0.1)))
    L = rng.random() * (5.5 - 4.8) + 4.8
    W = rng.random() * (2.2 - 1.8) + 1.8
    ego = {"body": (L, W, 0.38 * L), "state": np.array([start[0], start[1], heading, speed])}
    others = []
    if multi:
        sc = cases["scenarios"][case]
        seq = cases["car_sequence_suite"][case] or {}
        if sc:
            for k, (s, at) in enumerate(zip(sc["agent_states"], sc["agent_attributes"])):
                st = carla_to_net_state(s)
                body = (float(at[0]), float(at[1]), 0.38 * float(at[0]))
                rep = seq.get(k + 1)             # agent index k+1 (the ego is 0)
                if rep is not None:
                    others.append({"body": body, "state": carla_to_net_state(rep[0]), "mode": capi.MODE_HOST,
                                   "replay": carla_to_net_state(np.asarray(rep, dtype=np.float64)), "kind": "scenario"})
                else:
                    others.append({"body": body, "state": st, "mode": capi.MODE_MODEL, "replay": None, "kind": "scenario"})
        town = cases["locations"][case]
        files = sorted(f for f, d in cases["background_traffic"].items()
                       if f.split("_")[1] == town and len(d["agent_states"]) + d["agent_density"] < 100)
        snap = cases["background_traffic"][files[int(rng.integers(len(files)))]]
        ego_xy = ego["state"][:2]
        fixed = [ego_xy] + [o["state"][:2] for o in others]
        for s, at in zip(snap["agent_states"], snap["agent_attributes"]):
            st = carla_to_net_state([s["center"]["x"], s["center"]["y"], s["orientation"], s["speed"]])
            st[:2] = lanes.project(st[:2], hint=(math.cos(st[2]), math.sin(st[2])))[0]
            if _route_distance(st[:2], wps)[0] > traffic_radius and np.linalg.norm(st[:2] - ego_xy) > traffic_radius:
                continue
            if min(np.linalg.norm(st[:2] - f) for f in fixed) < 10.0:
                continue
            body = (float(at["length"]), float(at["width"]), float(at["rear_axis_offset"]))
            others.append({"body": body, "state": st, "mode": capi.MODE_MODEL, "replay": None, "kind": "traffic",
                           "snapshot": snap.get("random_seed")})
        ego["snapshot"] = f"{town}_{snap['agent_density']}_{snap['random_seed']}"
    return {"case": case, "init": init, "multi": multi, "town": cases["locations"][case], "ego": ego,
            "waypoints": wps, "others": others}


SNAPSHOT_KEEP_BEYOND = 100.0   # m: TorchDriveEnv keeps snapshot agents this far from the ego
FILL_RADIUS = 120.0            # m: and initialises the rest within this radius (INITIALIZE_FOV)
FILL_TOTAL = 95                # agents TorchDriveEnv asks for in all


def _snapshot(cases, town, rng):
    files = sorted(f for f, d in cases["background_traffic"].items()
                   if f.split("_")[1] == town and len(d["agent_states"]) + d["agent_density"] < 100)
    return cases["background_traffic"][files[int(rng.integers(len(files)))]]


def make_init_lanelet2(cases, case: int, init: int, multi: bool, lanes: "towns.Lanes", seed=0):
    """One TorchDriveEnv initialisation on torchdrivesim's Lanelet2 map (the
    library's frame): see the module docs."""
    rng = np.random.default_rng([seed, case, init, int(multi), 2])
    town = towns.check_town(cases["locations"][case])
    wps = carla_to_net_xy(np.asarray(cases["waypoint_suite"][case], dtype=np.float64))
    p0, p1 = wps[0], wps[1]
    start = p0 + rng.random() * (p1 - p0)
    speed = rng.random() * 10.0
    heading = float(wrap(lanes.nearest(start, hint=p1 - p0, radius=3.0)[3] + rng.normal(0, 0.1)))
    L = rng.random() * (5.5 - 4.8) + 4.8
    W = rng.random() * (2.2 - 1.8) + 1.8
    body = (L, W, rng.random() * (0.97 - 0.82) + 0.82)
    others = []
    snap_name = None
    if multi:
        snap = _snapshot(cases, town, rng)
        snap_name = f"{town}_{snap['agent_density']}_{snap['random_seed']}"
        a0 = snap["agent_attributes"][0]
        body = (float(a0["length"]), float(a0["width"]), float(a0["rear_axis_offset"]))
        sc = cases["scenarios"][case]
        seq = cases["car_sequence_suite"][case] or {}
        if sc:
            for k, (st, at) in enumerate(zip(sc["agent_states"], sc["agent_attributes"])):
                b = (float(at[0]), float(at[1]), float(at[2]))
                rep = seq.get(k + 1)             # agent index k+1 (the ego is 0)
                if rep is not None:
                    others.append({"body": b, "state": carla_to_net_state(rep[0]), "mode": capi.MODE_HOST,
                                   "replay": carla_to_net_state(np.asarray(rep, dtype=np.float64)), "kind": "scenario"})
                else:
                    others.append({"body": b, "state": carla_to_net_state(st), "mode": capi.MODE_MODEL, "replay": None,
                                   "kind": "scenario"})
        ego_xy = start
        for st, at in zip(snap["agent_states"], snap["agent_attributes"]):
            s4 = carla_to_net_state([st["center"]["x"], st["center"]["y"], st["orientation"], st["speed"]])
            if np.linalg.norm(s4[:2] - ego_xy) > SNAPSHOT_KEEP_BEYOND:
                others.append({"body": (float(at["length"]), float(at["width"]), float(at["rear_axis_offset"])),
                               "state": s4, "mode": capi.MODE_MODEL, "replay": None, "kind": "traffic"})
        kept = 1 + len(others)
        near = sum(1 for o in others if np.linalg.norm(o["state"][:2] - ego_xy) < FILL_RADIUS) + 1
        fill = max(FILL_TOTAL - kept, int(snap["agent_density"])) - near
        if fill > 0:
            avoid = [ego_xy] + [o["state"][:2] for o in others]
            for sp in towns.spawn_cars(lanes, fill, rng, centre=ego_xy, radius=FILL_RADIUS, avoid=avoid, route_len=5.0,
                                       n_waypoints=0):
                L2 = float(rng.uniform(4.2, 5.2))
                others.append({"body": (L2, float(rng.uniform(1.8, 2.1)), 0.39 * L2), "state": sp.state,
                               "mode": capi.MODE_MODEL, "replay": None, "kind": "traffic"})
    ego = {"body": body, "state": np.array([start[0], start[1], heading, speed]), "snapshot": snap_name}
    return {"case": case, "init": init, "multi": multi, "town": town, "ego": ego, "waypoints": wps, "others": others}


def load_env(lib, job, town):
    """(map, lanes, light program or None) for a job's town: our SUMO net
    (maps="net", lights from the net's own programs) or torchdrivesim's
    Lanelet2 file (maps="lanelet2", lights from its controller)."""
    if job.get("maps", "net") == "lanelet2":
        tf = towns.town_files(town)
        m = lib.load_map(tf.osm, left_handed=True)
        lanes = towns.Lanes(tf.osm)
        return m, lanes, towns.LightProgram(m, tf.stoplines, tf.controller)
    towns.check_town(town)
    net = Path(job["maps_root"]) / f"carla_{town}.net.xml"
    return lib.load_map(net), LaneIndex(net), None


def drop_bad_traffic(lib, m, init):
    """Removes traffic agents that are off road or overlap another agent at the
    start, checked by the library (a model-free scene, all host agents, one step)."""
    traffic = [o for o in init["others"] if o["kind"] == "traffic"]
    if not traffic:
        return init, 0
    sc = capi.Scene(None, m, seed=0)
    ego = sc.add_agent(init["ego"]["body"], init["ego"]["state"], capi.MODE_HOST)
    ids = [sc.add_agent(o["body"], o["state"], capi.MODE_HOST) for o in init["others"]]
    sc.step()
    keep, dropped = [], 0
    for o, i in zip(init["others"], ids):
        r = sc.report(i)
        if o["kind"] == "traffic" and (r.off_road or r.collision):
            dropped += 1
        else:
            keep.append(o)
    init = dict(init, others=keep)
    return init, dropped


def start_check(lib, m, init) -> dict:
    """The ego's own infractions at its start state (alignment check)."""
    sc = capi.Scene(None, m, seed=0)
    ego = sc.add_agent(init["ego"]["body"], init["ego"]["state"], capi.MODE_HOST)
    sc.step()
    r = sc.report(ego)
    return {"off_road": bool(r.off_road), "red_light": bool(r.red_light)}


def load_ego_policy(spec: str, limits):
    """An ego policy for the harness, from "ppo:PATH" or "sac:PATH": a
    stable-baselines3 model saved by python/examples/train_ppo.py, trained on
    citra.gym.WaypointSuiteEnv behind gymnasium's RescaleAction to [-1, 1].
    Returns policy(obs) -> (acceleration, steering) in the library's units,
    obs as the environment gives it ({"birdview": [C, H, W], "speed": [1]});
    the policy acts deterministically. `limits`: the model's info (action
    bounds)."""
    kind, _, path = spec.partition(":")
    if kind not in ("ppo", "sac") or not path:
        raise ValueError(f"ego policy {spec!r}: expected ppo:PATH or sac:PATH")
    import stable_baselines3 as sb3   # only a policy evaluation needs it (pip install -e "./python[rl]")
    from citra.gym import action_from_unit
    algo = sb3.PPO if kind == "ppo" else sb3.SAC
    agent = algo.load(path, device="cpu")

    def policy(obs):
        unit, _ = agent.predict(obs, deterministic=True)
        return action_from_unit(unit, limits)                     # RescaleAction's inverse
    return policy


def run_episode(model, m, init, seed, cond: str, target_speed=None, frames=None, frame_every=2, view=None,
                distance_cutoffs=(0.25, 0.5), lights=None, ego_policy=None):
    """cond: "-", "W" or "TS" (target_speed m/s). Returns a result dict.
    frames: a list to receive top-down RGBA frames (for GIFs).
    lights: uint32 [EPISODE_STEPS, map lights] set before each step (None:
    the map's own light programs run).
    ego_policy: None (the model drives the ego) or a callable obs -> (a, steer)
    (load_ego_policy): the ego is then a host-action agent, driven through the
    library's kinematics by the policy, which sees what citra.gym gives it:
    the ego's birdview (its current waypoint drawn) and its speed, rendered
    before each step once the recorded cars and lights of that step are set.
    The traffic, starts, lights and seeds are the same either way."""
    sc = capi.Scene(model, m, seed=seed)
    ego_mode = capi.MODE_MODEL if ego_policy is None else capi.MODE_HOST_ACTION
    ego = sc.add_agent(init["ego"]["body"], init["ego"]["state"], ego_mode)
    if ego_policy is not None:
        from citra.gym import ego_observation      # what citra.gym's policies are trained on
        birdview = np.zeros(sc.scene.birdview_shape, np.float32)
        max_speed = float(model.info.max_speed)
    host_ids, host_tracks = [], []
    for o in init["others"]:
        i = sc.add_agent(o["body"], o["state"], o["mode"])
        if o["mode"] == capi.MODE_HOST:
            host_ids.append(i)
            host_tracks.append(o["replay"])
    host_ids = np.array(host_ids, dtype=np.uint64)
    if lights is None:
        sc.run_light_programs(True)
    rewards = [TDEReward(init["waypoints"], distance_cutoff=c) for c in distance_cutoffs]
    if cond == "W":
        sc.set_waypoints(ego, rewards[0].remaining())
    if cond == "TS":
        sc.set_target_speed(ego, target_speed)
    prev = init["ego"]["state"].copy()
    speeds = []
    term = None
    steps = 0
    n_agents = 1 + len(init["others"])
    for t in range(EPISODE_STEPS):
        if len(host_ids):
            st = np.ascontiguousarray([tr[min(t, len(tr) - 1)] for tr in host_tracks], dtype=np.float64)
            st[:, 3] = np.clip(st[:, 3], 0, None)
            sc.set_states(host_ids, st)
        if lights is not None:
            sc.set_lights(lights[t])
        if ego_policy is not None:
            acc, steer = ego_policy(ego_observation(sc.scene, ego, prev[3], max_speed, birdview))
            sc.scene.set_action(ego, float(acc), float(steer))
        sc.step()
        steps += 1
        r = sc.report(ego)
        now = np.array([r.state.x, r.state.y, r.state.heading, r.state.speed])
        hit = False
        for k, rw in enumerate(rewards):
            _, h = rw.step(prev, now)
            hit = hit or (k == 0 and h)
        if hit and cond == "W":
            sc.set_waypoints(ego, rewards[0].remaining())
        speeds.append(now[3])
        prev = now
        if frames is not None and (t % frame_every == 0):
            frames.append(sc.topdown(view["center"] if view and "center" in view else now[:2],
                                     **{k: v for k, v in (view or {}).items() if k != "center"}))
        if r.collision or r.off_road or r.red_light:
            term = "collision" if r.collision else ("off_road" if r.off_road else "red_light")
            break
    return {"case": init["case"], "init": init["init"], "cond": cond, "target_speed": target_speed,
            "steps": steps, "termination": term, "collision": term == "collision", "off_road": term == "off_road",
            "red_light": term == "red_light", "waypoints_reached": rewards[0].reached,
            "return": rewards[0].total, "return_cutoff_0.5": rewards[1].total, "agents": n_agents,
            "speeds": np.asarray(speeds, dtype=np.float32)}


def ts_reached(ep, target, eps=1.0) -> bool:
    return bool((np.abs(ep["speeds"] - target) <= eps).any())


def run_job(job):
    """job: model_path, multi, case, inits (list), samples, conds [(cond, ts)], seed, traffic_radius,
    maps ("net": our SUMO nets under maps_root, the default; "lanelet2": torchdrivesim's files)."""
    lib = capi.Citra()
    model = lib.load_model(job["model_path"])
    ego_policy = load_ego_policy(job["ego_policy"], model.info) if job.get("ego_policy") else None
    cases = load_cases(Path(job["wheel"]))
    town = cases["locations"][job["case"]]
    m, lanes, program = load_env(lib, job, town)
    l2 = program is not None
    out, checks, errors = [], [], []
    t0, c0 = time.time(), time.process_time()
    for i in job["inits"]:
        if l2:
            init = make_init_lanelet2(cases, job["case"], i, job["multi"], lanes, job.get("seed", 0))
        else:
            init = make_init(cases, job["case"], i, job["multi"], lanes, job.get("traffic_radius", 35.0), job.get("seed", 0))
        init, dropped = drop_bad_traffic(lib, m, init)
        chk = start_check(lib, m, init)
        checks.append({"case": job["case"], "init": i, "ego_start_off_road": chk["off_road"], "traffic_dropped": dropped,
                       "agents": 1 + len(init["others"])})
        # the same light phases for every condition and sample of an initialisation (common random numbers)
        lights = program.states(EPISODE_STEPS, np.random.default_rng([job.get("seed", 0), job["case"], i, 3])) if l2 else None
        for cond, ts in job["conds"]:
            for k in range(job["samples"]):
                seed = (job.get("seed", 0) * 1_000_003 + job["case"] * 10007 + i * 101 + k) & 0xFFFFFFFF
                try:
                    ep = run_episode(model, m, init, seed, cond, ts, lights=lights, ego_policy=ego_policy)
                except capi.CitraError as e:   # counted and reported, left out of the rates
                    errors.append(f"case {job['case']} init {i} {cond} {ts} sample {k}: {e}")
                    continue
                ep["sample"] = k
                out.append(ep)
    return {"episodes": out, "checks": checks, "errors": errors, "seconds": time.time() - t0,
            "cpu_seconds": time.process_time() - c0, "job": {k: v for k, v in job.items() if k != "wheel"}}


def summarise(episodes, target_speed=None) -> dict:
    """Rates over episodes (the paper's Tables 3-4 columns)."""
    if not episodes:
        return {}
    f = lambda k: mean_and_se([float(e[k]) for e in episodes])
    out = {}
    for k, name in [("collision", "collision_rate"), ("off_road", "off_road_rate"), ("red_light", "traffic_light_violation_rate"),
                    ("waypoints_reached", "avg_waypoints"), ("steps", "avg_episode_length"), ("return", "avg_return"),
                    ("return_cutoff_0.5", "avg_return_cutoff_0.5")]:
        out[name], out[name + "_se"] = f(k)
    if target_speed is not None:
        out["target_speed_reach_pct"], out["target_speed_reach_pct_se"] = [100 * v for v in mean_and_se(
            [float(ts_reached(e, target_speed)) for e in episodes])]
    out["episodes"] = len(episodes)
    out["avg_agents"] = float(np.mean([e["agents"] for e in episodes]))
    return out
