"""In-distribution evaluation (the paper's Tables 1 and 2) through libcitra.

Per validation segment and sample: a scene on the segment's map (one map
handle per location, reused), the ego added as MODEL at its first recorded
state (the only observation), every other agent as HOST replayed from the
recording (classmates forcing). Agents absent at a frame are *parked* far
away (PARK_X + 20 m * k, PARK_Y), never removed, so ids stay fixed. Lights
are set every step from the recording (map lights the recording does not
know stay OFF).

Step order: the scene holds everyone at frame t-1; citra_scene_step renders
the ego's birdview, runs the model, moves the ego to t and checks
infractions; then the host agents and lights are set to frame t. The
library's collision check therefore compares the ego at t with the others at
t-1 (`collision_rate`); `collision_rate_sync` is our own box test of the ego
at t against the others at t (both are reported).

Conditions ("as in the paper"): waypoint = the ego's recorded position at
the last frame of the horizon, target speed = its recorded speed there.
Samples differ by the scene seed only; seeds are shared across models and
conditions (common random numbers).
"""
from __future__ import annotations

import json
import math
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import capi
from .metrics import box_corners, boxes_overlap, mean_and_se, segment_metrics

COND_SETS = {"-": (False, False), "W": (True, False), "TS": (False, True), "W/TS": (True, True)}
MODEL_ROWS = {
    "itra": ["-"],
    "control_itra_last_timestep": ["-", "W", "TS", "W/TS"],
    "control_itra": ["-", "W", "TS", "W/TS"],
}
MODEL_LABELS = {"itra": "ITRA", "control_itra_last_timestep": "Control-ITRA (Last Timestep)",
                "control_itra": "Control-ITRA", "fixture": "fixture (hand-made controller)",
                "data": "Recorded data (replay)"}


def select_segments(root, n, seed=0, split="val"):
    """A documented random subset: every (shard, index) of the split, sorted,
    then `n` drawn without replacement with numpy default_rng(seed)."""
    from citra_data.loader import list_shards
    refs = []
    for p in list_shards(split, root):
        with np.load(p, allow_pickle=False) as z:
            k = len(z["seg_start"])
        refs += [(str(p.relative_to(root)), i) for i in range(k)]
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(refs), size=min(n, len(refs)), replace=False)
    return [refs[i] for i in sorted(pick)]


class SegmentCache:
    def __init__(self, root):
        from citra_data.loader import Shard
        self.root = Path(root)
        self._Shard = Shard
        self.shards = {}

    def get(self, ref):
        path, i = ref
        if path not in self.shards:
            self.shards[path] = self._Shard(self.root / path, self.root)
        return self.shards[path].segment(int(i))


class MapCache:
    def __init__(self, lib, root, junctions_from_lanes=False):
        self.lib, self.root, self.maps = lib, Path(root), {}
        self.junctions_from_lanes = junctions_from_lanes

    def get(self, rel):
        if rel not in self.maps:
            self.maps[rel] = self.lib.load_map(self.root / rel, junctions_from_lanes=self.junctions_from_lanes)
        return self.maps[rel]


def trained_map_options(model_path) -> dict:
    """The map-loading options a model was trained with (its citra.spec's
    training recipe), so that in-distribution rollouts render the dataset's
    SUMO nets as training did. {} for models that record none."""
    if not model_path:
        return {}
    import onnxruntime as ort
    from citra import contract
    sess = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    spec = json.loads(sess.get_modelmeta().custom_metadata_map.get(contract()["metadata_key"], "{}"))
    recipe = (spec.get("training") or {}).get("recipe") or {}
    return {"junctions_from_lanes": True} if recipe.get("junctions_from_lanes") else {}


@dataclass
class Prepared:
    """Per-segment arrays precomputed once for all samples."""
    host: np.ndarray      # [T, N-1, 4] host states, absent agents parked
    present: np.ndarray   # [T, N-1] bool
    lights: np.ndarray    # [T, L_map] uint32
    bodies: np.ndarray    # [N, 3]
    gt: np.ndarray        # [T, 4] ego


def prepare(seg, m: capi.Map, T: int) -> Prepared:
    N = seg.num_agents
    st = seg.states[:, :T].copy()
    st[..., 3] = np.clip(st[..., 3], 0.0, 200.0)
    host = np.ascontiguousarray(st[1:].transpose(1, 0, 2))                 # [T, N-1, 4]
    present = seg.mask[1:, :T].T.copy()
    park = np.stack([capi.PARK_X + 20.0 * np.arange(N - 1), np.full(N - 1, capi.PARK_Y),
                     np.zeros(N - 1), np.zeros(N - 1)], 1)
    for t in range(T):
        host[t, ~present[t]] = park[~present[t]]
    lm = m.light_mapping(seg.light_ids)
    L = len(lm)
    lights = np.zeros((T, L), dtype=np.uint32)
    if L and len(seg.light_ids):
        ok = lm >= 0
        lights[:, ok] = seg.light_states[:T][:, lm[ok]].astype(np.uint32)
    bodies = np.stack([seg.length, seg.width, seg.lr], 1).astype(np.float64)
    return Prepared(np.ascontiguousarray(host), present, np.ascontiguousarray(lights), bodies,
                    seg.states[0, :T].copy())


def _sync_collision(ego_state, body, host_t, present_t, bodies_others) -> bool:
    d = np.hypot(host_t[:, 0] - ego_state[0], host_t[:, 1] - ego_state[1])
    near = np.nonzero(present_t & (d < 0.5 * (body[0] + bodies_others[:, 0]) + 1.0))[0]
    if len(near) == 0:
        return False
    a = box_corners(ego_state[0], ego_state[1], ego_state[2], body[0], body[1])
    for j in near:
        b = box_corners(host_t[j, 0], host_t[j, 1], host_t[j, 2], bodies_others[j, 0], bodies_others[j, 1])
        if boxes_overlap(a, b):
            return True
    return False


def rollout(model, m, prep: Prepared, T, seed, waypoint=None, target_speed=None, replay=False):
    """One closed-loop ego rollout; returns (traj [T, 4], flags [T, 4] bool:
    collision, off_road, red_light, collision_sync at each step; row 0 is
    the observed frame, all False).
    replay=True: the ego is host-driven along its recording in a scene
    without a model (the data's own infraction rates)."""
    sc = capi.Scene(None if replay else model, m, seed=seed)
    ego = sc.add_agent(prep.bodies[0], prep.gt[0], capi.MODE_HOST if replay else capi.MODE_MODEL)
    ids = np.array([sc.add_agent(prep.bodies[k + 1], prep.host[0, k], capi.MODE_HOST)
                    for k in range(prep.host.shape[1])], dtype=np.uint64)
    if waypoint is not None:
        sc.set_waypoints(ego, [waypoint])
    if target_speed is not None:
        sc.set_target_speed(ego, target_speed)
    sc.set_lights(prep.lights[0])
    traj = np.zeros((T, 4))
    traj[0] = prep.gt[0]
    flags = np.zeros((T, 4), dtype=bool)
    ego_id = np.array([ego], dtype=np.uint64)
    lib_w = lib_ts = False
    for t in range(1, T):
        if replay:
            sc.set_states(ego_id, np.ascontiguousarray(prep.gt[t:t + 1]))
        sc.step()
        r = sc.report(ego)
        s = r.state
        traj[t] = (s.x, s.y, s.heading, s.speed)
        flags[t, 0], flags[t, 1], flags[t, 2] = r.collision, r.off_road, r.red_light
        flags[t, 3] = _sync_collision(traj[t], prep.bodies[0], prep.host[t], prep.present[t], prep.bodies[1:])
        sc.set_states(ids, prep.host[t])
        sc.set_lights(prep.lights[t])
    lib = {"lib_waypoint_reached": r.waypoints_reached >= 1, "lib_target_speed_reached": bool(r.target_speed_ever_reached)}
    return traj, flags, lib


def sample_seed(ref, k):
    return (zlib.crc32(f"{ref[0]}#{ref[1]}".encode()) * 16 + k) & 0xFFFFFFFF


MOVING_PATH_M = 5.0     # a segment's ego "moves" when its recorded path over the horizon is longer than this


def moving_egos(root, n, maps, T, seed=20240611):
    """The diagnosis scripts' sample: among select_segments(root, 3 n, seed), in
    that order, the first `n` whose ego moves (recorded path over T steps longer
    than MOVING_PATH_M), each as (ref, map, prepared). The gate's own lists
    are gate.indist_lists."""
    segments = SegmentCache(root)
    found = 0
    for ref in select_segments(root, 3 * n, seed=seed):
        if found >= n:
            return
        seg = segments.get(ref)
        m = maps.get(seg.map_path)
        prep = prepare(seg, m, T)
        if np.linalg.norm(np.diff(prep.gt[:, :2], axis=0), axis=1).sum() <= MOVING_PATH_M:
            continue
        found += 1
        yield ref, m, prep
FLAG_NAMES = ["collision", "off_road", "red_light", "collision_sync"]


def run_job(job):
    """job: dict(model_path, model_name, cond, T, horizons, refs, samples, root).
    Rolls out for T steps; metrics for every horizon in job["horizons"]
    (<= T; an unconditioned 8 s rollout cropped to 4 s is exactly the 4 s
    rollout). Returns per-segment metric dicts per horizon and the rollout
    speeds (for the figure)."""
    lib = capi.Citra()
    root = Path(job["root"])
    replay = job["model_name"] == "data"
    model = None if replay else lib.load_model(job["model_path"])
    maps, segs = MapCache(lib, root, **trained_map_options(None if replay else job["model_path"])), SegmentCache(root)
    T, cond = job["T"], job["cond"]
    horizons = job.get("horizons", [T])
    use_w, use_ts = COND_SETS[cond]
    per_seg = {H: [] for H in horizons}
    speeds, errors = [], []
    t0 = time.time()
    for ref in job["refs"]:
        seg = segs.get(ref)
        m = maps.get(seg.map_path)
        prep = prepare(seg, m, T)
        wp = prep.gt[-1, :2] if use_w else None
        ts = float(prep.gt[-1, 3]) if use_ts else None
        K = 1 if replay else job["samples"]
        trajs, flags, libf = [], [], []
        try:
            for k in range(K):
                tr, fl, lf = rollout(model, m, prep, T, sample_seed(ref, k), wp, ts, replay=replay)
                trajs.append(tr)
                flags.append(fl)
                libf.append(lf)
        except capi.CitraError as e:          # counted and reported, the segment is left out of this row
            errors.append(f"{ref[0]}#{ref[1]}: {e}")
            continue
        trajs, flags = np.stack(trajs), np.stack(flags)
        for H in horizons:
            gt = prep.gt[:H]
            met = segment_metrics(trajs[:, :H], gt, waypoint=gt[-1, :2], target_speed=float(gt[-1, 3]))
            met["moving"] = bool(np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1).sum() > MOVING_PATH_M)
            anyf = flags[:, :H].any(axis=1)          # [K, 4]
            for j, key in enumerate(FLAG_NAMES):
                met[key + "_rate"] = float(anyf[:, j].mean())
            if H == T and use_w:
                met["lib_waypoint_reach_rate"] = float(np.mean([f["lib_waypoint_reached"] for f in libf]))
            if H == T and use_ts:
                met["lib_target_speed_reach_rate"] = float(np.mean([f["lib_target_speed_reached"] for f in libf]))
            per_seg[H].append(met)
        if job.get("keep_speeds"):
            speeds.append(trajs[:, 1:, 3].astype(np.float32).ravel())
    return {"model": job["model_name"], "cond": cond, "per_seg": per_seg, "seconds": time.time() - t0,
            "speeds": np.concatenate(speeds) if speeds else None,
            "gt_speeds": np.concatenate([segs.get(r).states[0, 1:T, 3] for r in job["refs"]]).astype(np.float32)
            if job.get("keep_speeds") else None,
            "part": job.get("part", 0), "errors": errors}


METRIC_ORDER = ["ADE", "minADE", "FDE", "minFDE", "miss_rate", "MFD", "collision_rate",
                "waypoint_reach_rate", "target_speed_reach_rate", "off_road_rate",
                "collision_sync_rate", "red_light_rate", "lib_waypoint_reach_rate", "lib_target_speed_reach_rate"]


def aggregate(per_seg: list[dict]) -> dict:
    out = {}
    for k in METRIC_ORDER:
        vals = [d[k] for d in per_seg if k in d]
        if vals:
            mu, se = mean_and_se(vals)
            out[k] = mu
            out[k + "_se"] = se
    out["segments"] = len(per_seg)
    mv = [d for d in per_seg if d.get("moving")]
    if mv and len(mv) < len(per_seg):
        out["moving"] = aggregate(mv)
    return out


def make_jobs(models: dict, refs, samples, root, horizons=(40, 80), parts=2, include_data=True):
    """models: name -> path. Unconditioned rows are rolled out once for the
    longest horizon and cropped (identical rollouts: same seeds, causal
    model, no conditions); conditioned rows are rolled out per horizon since
    their conditions come from the horizon's last frame."""
    jobs = []
    chunks = [refs[i::parts] for i in range(parts)]
    Tmax = max(horizons)
    for name, path in models.items():
        for cond in MODEL_ROWS.get(name, ["-", "W", "TS", "W/TS"]):
            runs = [(Tmax, list(horizons))] if cond == "-" else [(T, [T]) for T in horizons]
            for T, hs in runs:
                for p, ch in enumerate(chunks):
                    jobs.append({"model_path": str(path), "model_name": name, "cond": cond, "T": T,
                                 "horizons": hs, "refs": ch, "samples": samples, "root": str(root), "part": p,
                                 "keep_speeds": cond == "-"})
    if include_data:
        for p, ch in enumerate(chunks):
            jobs.append({"model_path": "", "model_name": "data", "cond": "-", "T": Tmax, "horizons": list(horizons),
                         "refs": ch, "samples": 1, "root": str(root), "part": p})
    jobs.sort(key=lambda j: -(j["T"] * j["samples"]))
    return jobs
