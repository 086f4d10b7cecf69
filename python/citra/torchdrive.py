"""TorchDriveEnv's driving tasks without its service: its scenario files,
torchdrivesim's CARLA maps and light controllers, and its reward.

Nothing here is committed to this repository or bundled with the package:
the PyPI wheels `torchdriveenv==0.1.1` (scenarios: `data/training_cases.yml`,
`data/validation_cases.yml`, `resources/background_traffic/*.json`) and
`torchdrivesim==0.2.3` (maps: `resources/maps/carla_TownXX/carla_TownXX.osm`,
`_stoplines.json`, `_traffic_light_controller.json`) are downloaded at run
time with `pip download --no-deps` into a cache folder ($CITRA_CACHE, default
$XDG_CACHE_HOME/citra or ~/.cache/citra) and read from there.

Towns: only TOWNS are ever loaded (an allow-list: the other CARLA towns of
the wheels are kept for an acceptance test outside this repository and are
never read). TorchDriveEnv's validation cases all lie in allowed towns; its
training cases in other towns are dropped by load_cases (82 of its 100 remain).

Frames: CARLA and torchdrivesim are left-handed (y south). The maps are
loaded with `left_handed=True`, so the library's frame is CARLA's mirrored
in y; every CARLA state from the wheels goes through carla_to_map_state
(y -> -y, heading -> -heading).
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import subprocess
import sys
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .map import Map

TDS_PACKAGE = ("torchdrivesim", "0.2.3")
TDE_PACKAGE = ("torchdriveenv", "0.1.1")
# The only towns ever loaded (an allow-list; see the module docs).
TOWNS = ("Town01", "Town03", "Town07", "Town10HD")
SPLITS = ("training", "validation")


def check_town(town: str) -> str:
    """The canonical town name ("Town03" from "carla_Town03" or "town03");
    anything not in TOWNS is refused (unknown, or reserved for an outside
    acceptance test; those are never named here)."""
    t = str(town).split("/")[-1].split(":")[-1].lower()
    t = t[len("carla_"):] if t.startswith("carla_") else t
    for k in TOWNS:
        if t == k.lower():
            return k
    raise ValueError(f"town {town!r} is not allowed (unknown, or reserved for an acceptance test): "
                     f"one of {', '.join(TOWNS)}")


# --- files ------------------------------------------------------------------------

def cache_dir() -> Path:
    """Where the wheels and the files taken from them are kept."""
    if os.environ.get("CITRA_CACHE"):
        return Path(os.environ["CITRA_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "citra"


@contextmanager
def _locked(d: Path):
    """One process at a time fills the cache (vector environments start many)."""
    d.mkdir(parents=True, exist_ok=True)
    with open(d / ".lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def fetch_wheel(package: tuple[str, str]) -> Path:
    """The wheel of (name, version), downloaded once into the cache."""
    name, version = package
    d = cache_dir()
    whl = d / f"{name}-{version}-py3-none-any.whl"
    if whl.exists():
        return whl
    with _locked(d):
        if not whl.exists():
            r = subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "-q", f"{name}=={version}",
                                "-d", str(d)], capture_output=True, text=True)
            if r.returncode != 0 or not whl.exists():
                raise RuntimeError(f"pip download {name}=={version} failed ({r.returncode}): {r.stderr[-2000:]}")
    return whl


@dataclass(frozen=True)
class TownFiles:
    """torchdrivesim's files of one town, extracted into the cache."""

    town: str
    osm: Path
    stoplines: Path
    controller: Path


def town_files(town: str) -> TownFiles:
    town = check_town(town)
    whl = fetch_wheel(TDS_PACKAGE)
    out = cache_dir() / f"{TDS_PACKAGE[0]}-{TDS_PACKAGE[1]}" / f"carla_{town}"
    names = {"osm": f"carla_{town}.osm", "stoplines": f"carla_{town}_stoplines.json",
             "controller": f"carla_{town}_traffic_light_controller.json"}
    if not all((out / n).exists() for n in names.values()):
        with _locked(cache_dir()):
            out.mkdir(parents=True, exist_ok=True)
            with zipfile.ZipFile(whl) as z:
                for n in names.values():
                    if not (out / n).exists():
                        tmp = out / (n + ".part")
                        tmp.write_bytes(z.read(f"torchdrivesim/resources/maps/carla_{town}/{n}"))
                        tmp.replace(out / n)
    return TownFiles(town, *(out / names[k] for k in ("osm", "stoplines", "controller")))


_MAPS: dict[str, Map] = {}


def load_town(town: str) -> Map:
    """torchdrivesim's Lanelet2 map of `town` through the library's loader
    (left-handed, origin 0, 0), loaded once per process."""
    town = check_town(town)
    if town not in _MAPS:
        _MAPS[town] = Map.load(town_files(town).osm, left_handed=True)
    return _MAPS[town]


# --- frames -------------------------------------------------------------------------

def wrap(a):
    return (np.asarray(a, dtype=np.float64) + math.pi) % (2 * math.pi) - math.pi


def carla_to_map_xy(xy) -> np.ndarray:
    """CARLA (left-handed) points -> the library's frame of a left-handed map: y -> -y."""
    p = np.array(xy, dtype=np.float64)
    p[..., 1] = -p[..., 1]
    return p


def carla_to_map_state(s) -> np.ndarray:
    """CARLA (x, y, heading, speed) -> the library's frame: y -> -y, heading -> -heading."""
    s = np.array(s, dtype=np.float64)
    s[..., 1] = -s[..., 1]
    s[..., 2] = wrap(-s[..., 2])
    return s


map_to_carla_xy = carla_to_map_xy          # the mirror is its own inverse
map_to_carla_state = carla_to_map_state


# --- scenarios ----------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One waypoint suite of TorchDriveEnv (a `WaypointSuite` entry), CARLA frame.

    index: its position in the wheel's yml file; waypoints [n, 2];
    scenario: the scripted agents (x, y, heading, speed, length, width,
    rear_axis_offset) [k, 7] or None; replay: scenario agent index (0-based,
    into `scenario`) -> its recorded states [T, 4] (TorchDriveEnv's
    `car_sequence_suite`, whose keys count the ego as agent 0)."""

    split: str
    index: int
    town: str
    waypoints: np.ndarray
    scenario: np.ndarray | None
    replay: dict


_CASES: dict[str, list[Case]] = {}


def load_cases(split: str = "training") -> list[Case]:
    """TorchDriveEnv's `training_cases.yml` or `validation_cases.yml` from the
    wheel, only the cases in allowed towns (TOWNS), in file order."""
    if split not in SPLITS:
        raise ValueError(f"split {split!r}: one of {SPLITS}")
    if split not in _CASES:
        import yaml
        with zipfile.ZipFile(fetch_wheel(TDE_PACKAGE)) as z:
            d = yaml.safe_load(z.read(f"torchdriveenv/data/{split}_cases.yml"))
        allowed = {t.lower() for t in TOWNS}
        out = []
        for k, loc in enumerate(d["locations"]):
            if str(loc).lower() not in allowed:
                continue           # a town kept for the outside acceptance test: never loaded
            sc = (d.get("scenarios") or [None] * (k + 1))[k]
            scenario = None
            if sc:
                scenario = np.array([list(s) + list(a) for s, a in zip(sc["agent_states"], sc["agent_attributes"])],
                                    dtype=np.float64)
            seq = (d.get("car_sequence_suite") or [None] * (k + 1))[k] or {}
            replay = {int(i) - 1: np.asarray(v, dtype=np.float64) for i, v in seq.items()}
            out.append(Case(split, k, check_town(loc), np.asarray(d["waypoint_suite"][k], dtype=np.float64), scenario,
                            replay))
        _CASES[split] = out
    return _CASES[split]


_SNAPSHOTS: dict[str, list[dict]] = {}


def background_snapshots(town: str) -> list[dict]:
    """The wheel's background-traffic snapshots of `town` that TorchDriveEnv
    may draw (`build_simulator`: agents + density < 100), sorted by file name."""
    town = check_town(town)
    if town not in _SNAPSHOTS:
        prefix = "torchdriveenv/resources/background_traffic/"
        snaps = []
        with zipfile.ZipFile(fetch_wheel(TDE_PACKAGE)) as z:
            for n in sorted(z.namelist()):
                if n.startswith(prefix) and n.endswith(".json") and Path(n).name.split("_")[1] == town:
                    d = json.loads(z.read(n))
                    if len(d["agent_states"]) + d["agent_density"] < 100:
                        d["file"] = Path(n).name
                        snaps.append(d)
        _SNAPSHOTS[town] = snaps
    return _SNAPSHOTS[town]


# --- lights -------------------------------------------------------------------------

class LightProgram:
    """torchdrivesim's traffic-light controller for one town, played by the
    library (citra_map_load_light_programs, format torchdrivesim): each map
    light (regulatory element) takes the state of the torchdrivesim
    traffic-light actor whose stop-line box is nearest to its ref_lines'
    mean midpoint, within MATCH_RADIUS (one light of Town03 has its nearest
    25 m away and stays OFF), and each state machine is a light program.
    `states` draws every machine's initial phase from `rng` and starts it
    there with its full duration, as torchdrivesim's
    TrafficLightStateMachine.reset; the library plays the rest. This gives
    exactly the states of the Python playback it replaced
    (onnx/tests/test_eval_gate.py keeps that one as the reference)."""

    MATCH_RADIUS = 3.0

    def __init__(self, m, stoplines_path, controller_path):
        self.map = m                                  # the town's citra.Map (left-handed, as town_env loads it)
        self.stoplines, self.controller = Path(stoplines_path), Path(controller_path)
        self.machines = json.loads(self.controller.read_text())
        lit = self.programs(None)
        self.program_of = [lit.light_program_of(j) for j in range(len(m.light_ids))]   # per map light, or None
        self.unmatched = [j for j, p in enumerate(self.program_of) if p is None]

    def programs(self, offsets):
        """The town's map with the controller's programs, each `offsets[k]`
        seconds into its cycle at time 0 (None: every machine at its lowest state)."""
        return self.map.load_light_programs(self.controller, format="torchdrivesim", stop_lines=self.stoplines,
                                            left_handed=True, match_radius=self.MATCH_RADIUS, offsets=offsets)

    def offsets(self, rng) -> list[float]:
        """Per machine, the start of a phase drawn from rng (one integer per
        machine, in file order, as the Python playback drew them): the
        durations of the phases before it on the cycle from the lowest state,
        the order the library plays them in."""
        out = []
        for fsm in self.machines:
            by_state = {int(p["state"]): p for p in fsm}
            cur = sorted(by_state)[int(rng.integers(len(fsm)))]
            s, t = min(by_state), 0.0
            while s != cur:
                t += float(by_state[s]["duration"])
                s = int(by_state[s]["next_state"])
            out.append(t)
        return out

    def states(self, steps, rng, dt=0.1) -> np.ndarray:
        """uint32 [steps, map lights] (LightState values): row t is what the
        lights show at time t * dt of a start drawn from rng (row 0: the
        reset). The evaluation shows row t during step t; TorchDriveEnv ticks
        its controller before each step, so citra.gym shows row t + 1."""
        lit = self.programs(self.offsets(rng))
        out = np.zeros((steps, len(self.program_of)), dtype=np.uint32)
        for t in range(steps):
            out[t] = lit.light_states_at(t * dt)
        return out


# --- reward ---------------------------------------------------------------------------

class TDEReward:
    """TorchDriveEnv's WaypointSuiteEnv reward and waypoint bookkeeping
    (torchdriveenv 0.1.1, gym_env.py, `get_reward`, `check_reach_target`,
    `step`): per step
        +distance_bonus   if the ego moved more than distance_cutoff this step
        -heading_penalty * (1 - cos(psi - psi_prev))
        +waypoint_bonus   when within `radius` (3 m, strictly) of the current
                          waypoint, which then advances by one; the first
                          current waypoint is index 1 (the ego starts between
                          waypoints 0 and 1).
    The defaults here are the paper's evaluation (cutoff 0.25 m); the wheel's
    EnvConfig default cutoff is 0.5 m."""

    def __init__(self, waypoints, distance_cutoff=0.25, waypoint_bonus=100.0, heading_penalty=25.0,
                 distance_bonus=1.0, radius=3.0, first_index=1):
        self.waypoints = [tuple(map(float, p)) for p in waypoints]
        self.idx = first_index
        self.cutoff, self.wb, self.hp, self.db, self.radius = distance_cutoff, waypoint_bonus, heading_penalty, distance_bonus, radius
        self.reached = 0
        self.total = 0.0
        self.last_terms = (0.0, 0.0, 0.0)   # distance, heading, waypoint parts of the last reward

    @property
    def current(self):
        return self.waypoints[self.idx] if self.idx < len(self.waypoints) else None

    def remaining(self):
        return self.waypoints[self.idx:]

    def step(self, prev, now) -> tuple[float, bool]:
        """prev, now: (x, y, heading, ...) before and after one 0.1 s step.
        Returns (reward, whether the current waypoint was reached)."""
        d = math.hypot(now[0] - prev[0], now[1] - prev[1])
        dist = self.db if d > self.cutoff else 0.0
        head = -self.hp * (1.0 - math.cos(now[2] - prev[2]))
        hit = False
        wp = 0.0
        w = self.current
        if w is not None and math.hypot(now[0] - w[0], now[1] - w[1]) < self.radius:
            wp = self.wb
            self.reached += 1
            self.idx += 1
            hit = True
        r = dist + head + wp
        self.last_terms = (dist, head, wp)
        self.total += r
        return r, hit
