"""A Gymnasium environment: TorchDriveEnv's waypoint suites, offline, with
Control-ITRA traffic and the library's renderer, kinematics and checks.

    import gymnasium as gym
    import citra.gym                                  # registers "citra/WaypointSuite-v0"

    env = gym.make("citra/WaypointSuite-v0", split="training")
    obs, info = env.reset(seed=0)                     # obs["birdview"] [9, 64, 64], obs["speed"] [1]
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    envs = gym.vector.SyncVectorEnv([lambda: citra.gym.WaypointSuiteEnv() for _ in range(16)])
    envs = citra.gym.BatchedVectorEnv(num_envs=16)    # the 16 scenes step in one library call, across threads

What it reproduces of TorchDriveEnv 0.1.1 (`torchdriveenv/gym_env.py`,
`WaypointSuiteEnv` on `GymEnv`; the definitions are cited where they are
used below), and where it differs:

- Tasks: the waypoint suites of its `data/training_cases.yml` (split
  "training": only the cases in the allowed towns Town01, Town03, Town07,
  Town10HD, 82 of 100; the others are dropped, see citra.torchdrive) or
  `data/validation_cases.yml` (split "validation": its 5 cases), read from
  the `torchdriveenv==0.1.1` wheel at run time, on `torchdrivesim==0.2.3`'s
  Lanelet2 maps loaded by the library (left-handed, so every CARLA
  coordinate is mirrored: y -> -y, heading -> -heading).
- Reset (`WaypointSuiteEnv.reset`, `set_start_pos`): a uniformly drawn
  case; the ego starts at p0 + u (p1 - p0), u ~ U(0, 1), between the first
  two waypoints, at speed U(0, 10) m/s, heading = the lane direction there +
  N(0, 0.1). TorchDriveEnv takes the direction of the first lanelet that
  contains the point; here the library's nearest lane whose direction is
  within 90 degrees of p1 - p0. Where the start point is off road
  TorchDriveEnv falls back to p0; so does this (the library's on-road test).
  Ego body (`build_simulator`): alone (`ego_only`) length U(4.8, 5.5), width
  U(1.8, 2.2), rear axle U(0.82, 0.97) m behind the centre; with traffic, the
  first snapshot agent's attributes.
- Traffic (`build_simulator`, not `ego_only`): a background snapshot of the
  town drawn from the wheel (agents + density < 100), whose agents farther
  than 100 m from the ego are kept, and the case's scenario agents; where
  TorchDriveEnv asks Inverted AI's service for max(95 - kept, density) more
  agents around the ego (within 120 m), cars are spawned on the library's
  lanes within 120 m (>= 10 m from every other agent, speed U(0, 8) m/s), as
  the repository's evaluation does (onnx/citra_eval/ood.py). Traffic that is
  off road or overlaps another agent at the start is dropped. Every
  background and scenario agent is driven by the Control-ITRA model
  (default: the embedded default model), unconditioned, with the scene's
  seeded latent noise; a scenario agent with a recorded sequence
  (`car_sequence_suite`) replays it as a host-driven agent and is handed to
  the model when the recording ends (TorchDriveEnv's `IAIWrapper` replay).
  With traffic="rules" citra.traffic's lane-following drivers drive the
  same cars instead (host-action agents; docs/gym.md).
- Lights: torchdrivesim's controller of the town played by the library's
  light programs (citra.torchdrive.LightProgram, citra_map_load_light_programs),
  a random phase per state machine at reset (TrafficLightStateMachine.reset),
  ticked 0.1 s before every step (`IAIWrapper.step`). TorchDriveEnv never ticks the lights when `ego_only`
  (there is no IAIWrapper); here they always run.
- Ego: a host-action agent (CITRA_CONTROL_MODE_HOST_ACTION): the action is
  integrated by the library's kinematic bicycle with the model's limits, as
  the model's own actions are. With `ego_model=True` the model drives the
  ego instead (shown its current waypoint; the action is ignored):
  Control-ITRA's own row beside a policy's.
- Action: Box([-max_deceleration, -max_steering], [max_acceleration,
  max_steering]) float32 from the model (citra.ModelInfo): acceleration in
  m/s^2 and steering in radians (slip angle at the box centre, positive to
  the left). TorchDriveEnv's action is normalised and left-handed
  (Box([-1, -0.3], [1, 0.3]), times (5 m/s^2, pi/2) by torchdrivesim's
  KinematicBicycle, steering positive to the right in the mirrored frame):
  wrap the env in TorchDriveEnvActions to take those.
- Observation: a dict. "birdview": float32 [C, H, W] in [0, 1], the ego's
  view as the model sees it (citra.Scene.render_birdview: ego-centred, the
  ego facing up, row 0 ahead; 64 x 64 at 0.6 m/px with the default model;
  CHANNELS describes the planes). The current waypoint is drawn in the
  "waypoint" plane. "speed": float32 [1], m/s. With `topdown=N`,
  "topdown": uint8 [N, N, 3], a north-up colour picture around the ego.
  TorchDriveEnv observes its own RGB birdview (uint8 [3, 64, 64]).
- Reward (`WaypointSuiteEnv.get_reward`): citra.torchdrive.TDEReward with
  EnvConfig's defaults (waypoint_bonus 100, heading_penalty 25,
  distance_bonus 1, distance_cutoff 0.5 m; the paper's configurations use
  0.25): +1 when the ego moved more than the cutoff in the step, -25 (1 -
  cos dpsi), +100 when within 3 m of the current waypoint (which then
  advances; `check_reach_target`, `step`). The waypoint plane shows the
  current waypoint after the step's bookkeeping.
- Termination (`is_terminated`, terminated_at_infraction): a collision,
  off-road or red-light violation of the ego in the step, by the library's
  checks (boxes overlap; a box point more than 0.5 m off the drivable area,
  torchdrivesim's offroad_threshold; entering a stop line while its light is
  red). Truncation (`is_truncated`): after max_environment_steps (200, 20 s).
- Info (`get_info`): offroad, collision, traffic_light_violation (bools),
  is_success, reached_waypoint_num, psi_smoothness, psi_reward, dist_reward,
  speed_smoothness as TorchDriveEnv's, plus case, town and termination.
"""
from __future__ import annotations

import math
from copy import deepcopy

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import concatenate, iterate

from . import torchdrive as tdv
from .errors import CitraError, Status
from .model import Model
from .scene import Scene, step_scenes
from .traffic import LaneFollowers, LaneGraph
from .types import ControlMode

ENV_ID = "citra/WaypointSuite-v0"
TRAFFIC_DRIVERS = ("model", "rules")   # who drives the other cars

# What the birdview planes show (every channel the runtime draws: the
# standard raster's nine, then lane_centres, oncoming_lanes, oncoming_lanes_net and yield_lines; a model's raster lists its own
# in model.info.raster.channels, in plane order).
CHANNELS = {
    "drivable_area": "1 where the road is drivable",
    "lane_boundaries": "lane markings and road edges",
    "other_agents": "the boxes of every other agent",
    "agent_fronts": "the front third of every agent's box, the ego's too (a direction cue)",
    "ego": "the ego's box",
    "waypoint": "the current waypoint, a disc of the waypoint radius",
    "light_red": "stop lines whose light is red",
    "light_yellow": "stop lines whose light is yellow",
    "light_green": "stop lines whose light is green",
    "lane_centres": "every lane's centre line, junction connectors included (not in the standard raster)",
    "oncoming_lanes": "the area of every lane running against the ego, by how much (not in the standard raster)",
    "oncoming_lanes_net": "oncoming_lanes of the lanes' net direction where they overlap (not in the standard raster)",
    "yield_lines": "give-way lines where a lane enters a junction without the right of way, by the share of its links "
                   "that yield (not in the standard raster)",
}

SNAPSHOT_KEEP_BEYOND = 100.0   # m: TorchDriveEnv keeps snapshot agents this far from the ego
FILL_RADIUS = 120.0            # m: and has the rest initialised within this radius
FILL_TOTAL = 95                # agents it asks for in all
TRAFFIC_CLEARANCE = 10.0       # m: spawned traffic keeps this far from every other agent

_DEFAULT_MODEL: Model | None = None


def default_model() -> Model:
    """The embedded default model, loaded once per process and shared by the
    environments of the process (scenes on one model take turns in it)."""
    global _DEFAULT_MODEL
    if _DEFAULT_MODEL is None:
        _DEFAULT_MODEL = Model.default()
    return _DEFAULT_MODEL


class WaypointSuiteEnv(gymnasium.Env):
    """TorchDriveEnv's WaypointSuiteEnv on the library (see the module docs).

    split: "training" or "validation"; cases: the cases' indices in the
    wheel's yml file to draw from (default: all of the split's allowed ones);
    model: the traffic model (a citra.Model, a path, or None for the embedded
    default); ego_only: no traffic (TorchDriveEnv's EnvConfig.ego_only);
    traffic_total: TorchDriveEnv's 95; the EnvConfig fields
    max_environment_steps, waypoint_bonus, heading_penalty, distance_bonus,
    distance_cutoff, terminated_at_infraction keep its defaults;
    render_mode "rgb_array" gives render() a north-up picture around the ego;
    topdown=N adds one of N x N pixels to the observation; ego_model=True:
    the model drives the ego too (shown its current waypoint, the action is
    ignored): Control-ITRA's own row beside a policy's. traffic: "model"
    (Control-ITRA drives the other cars) or "rules" (citra.traffic's
    lane-following drivers: IDM car following, stops at red, first come
    first served at junctions), the same cars and starts either way."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, split: str = "training", *, cases=None, model: Model | str | None = None,
                 ego_only: bool = False, traffic_total: int = FILL_TOTAL, max_environment_steps: int = 200,
                 waypoint_bonus: float = 100.0, heading_penalty: float = 25.0, distance_bonus: float = 1.0,
                 distance_cutoff: float = 0.5, terminated_at_infraction: bool = True,
                 render_mode: str | None = None, topdown: int | None = None, topdown_meters_per_pixel: float = 0.3,
                 render_size: int = 512, ego_model: bool = False, traffic: str = "model"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: one of {self.metadata['render_modes']}")
        if traffic not in TRAFFIC_DRIVERS:
            raise ValueError(f"traffic {traffic!r}: one of {TRAFFIC_DRIVERS}")
        self.traffic = traffic
        all_cases = tdv.load_cases(split)
        if cases is None:
            self.cases = list(all_cases)
        else:
            by_index = {c.index: c for c in all_cases}
            missing = [k for k in cases if k not in by_index]
            if missing:
                raise ValueError(f"{split} cases {missing} are not available (not in the file, or in a town that "
                                 f"is not allowed)")
            self.cases = [by_index[k] for k in cases]
        if not self.cases:
            raise ValueError("no cases to draw from")
        self.model = default_model() if model is None else (model if isinstance(model, Model) else Model.load(model))
        info = self.model.info
        self.limits = info
        self.channels = tuple(info.raster.channels)
        self.ego_only = bool(ego_only)
        self.ego_model = bool(ego_model)
        self.traffic_total = int(traffic_total)
        self.max_environment_steps = int(max_environment_steps)
        self.reward_config = dict(waypoint_bonus=float(waypoint_bonus), heading_penalty=float(heading_penalty),
                                  distance_bonus=float(distance_bonus), distance_cutoff=float(distance_cutoff))
        self.terminated_at_infraction = bool(terminated_at_infraction)
        self.render_mode = render_mode
        self.topdown = None if topdown is None else int(topdown)
        self.topdown_meters_per_pixel = float(topdown_meters_per_pixel)
        self.render_size = int(render_size)

        self.action_space = spaces.Box(low=np.array([-info.max_deceleration, -info.max_steering], dtype=np.float32),
                                       high=np.array([info.max_acceleration, info.max_steering], dtype=np.float32),
                                       dtype=np.float32)
        obs = {"birdview": spaces.Box(0.0, 1.0, shape=info.raster.shape, dtype=np.float32),
               "speed": spaces.Box(0.0, float(info.max_speed), shape=(1,), dtype=np.float32)}
        if self.topdown is not None:
            obs["topdown"] = spaces.Box(0, 255, shape=(self.topdown, self.topdown, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(obs)

        self._scene: Scene | None = None
        self._drivers: LaneFollowers | None = None
        self._lane_graphs: dict[str, LaneGraph] = {}
        self._lights_ctl: dict[str, tdv.LightProgram] = {}
        self._birdview = np.zeros(info.raster.shape, np.float32)

    # -- reset -------------------------------------------------------------------

    def _controller(self, town: str) -> tdv.LightProgram:
        if town not in self._lights_ctl:
            f = tdv.town_files(town)
            self._lights_ctl[town] = tdv.LightProgram(tdv.load_town(town), f.stoplines, f.controller)
        return self._lights_ctl[town]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """options: {"case": index} starts that case (its index in the yml file)."""
        super().reset(seed=seed)
        rng = self.np_random
        options = options or {}
        if "case" in options:
            match = [c for c in self.cases if c.index == int(options["case"])]
            if not match:
                raise ValueError(f"case {options['case']} is not one of this environment's cases")
            case = match[0]
        else:
            case = self.cases[int(rng.integers(len(self.cases)))]
        self.case = case
        m = tdv.load_town(case.town)
        self.map = m
        wps = tdv.carla_to_map_xy(case.waypoints)
        self.waypoints = wps

        # set_start_pos: between the first two waypoints, speed U(0, 10), lane direction + N(0, 0.1)
        p0, p1 = wps[0], wps[1]
        start = p0 + rng.random() * (p1 - p0)
        speed = rng.random() * 10.0
        if not m.point_on_road(float(start[0]), float(start[1])):
            start = p0.copy()
        heading = float(tdv.wrap(_lane_direction(m, start, p1 - p0) + rng.normal(0.0, 0.1)))
        body = (rng.random() * (5.5 - 4.8) + 4.8, rng.random() * (2.2 - 1.8) + 1.8, rng.random() * (0.97 - 0.82) + 0.82)

        others: list[dict] = []
        self._replays: list[tuple[int, np.ndarray, tuple]] = []
        ego_state = (float(start[0]), float(start[1]), heading, float(speed))
        if not self.ego_only:
            body, others = self._traffic(case, start, rng)
            others = _drop_bad_traffic(m, ego_state, body, others)

        self._scene = sc = Scene(m, self.model, seed=int(rng.integers(2 ** 63)))
        self.ego = sc.add_agent(ego_state, body=body,
                                mode=ControlMode.MODEL if self.ego_model else ControlMode.HOST_ACTION)
        rules = self.traffic == "rules"
        self._drivers = None
        if rules:
            if case.town not in self._lane_graphs:
                self._lane_graphs[case.town] = LaneGraph(m)
            self._drivers = LaneFollowers(m, limits=self.limits, seed=int(rng.integers(2 ** 63)),
                                          graph=self._lane_graphs[case.town])
        for o in others:
            if rules and o["mode"] == ControlMode.MODEL:
                o["mode"] = ControlMode.HOST_ACTION
            o["id"] = sc.add_agent(o["state"], body=o["body"], mode=o["mode"])
            o["traffic"] = o.get("replay") is None        # driven by the traffic's driver (not replayed)
            if rules and o["traffic"]:
                self._drivers.add(o["id"], o["state"], o["body"])
            if o.get("replay") is not None:
                self._replays.append((o["id"], o["replay"], o["body"]))
        self.agent_bodies = [body] + [o["body"] for o in others]
        self.others = others        # the other agents as placed: body, state, mode, kind, id (citra.pettingzoo picks egos here)
        self._lights = self._controller(case.town).states(self.max_environment_steps + 1, rng)
        if len(m.light_ids):
            sc.set_light_states(self._lights[0])

        self.reward = tdv.TDEReward(wps, **self.reward_config)
        self._show_waypoint()
        self.environment_steps = 0
        self.ego_state = np.array(ego_state)
        return self._obs(), {"case": case.index, "town": case.town, "agents": 1 + len(others)}

    def _traffic(self, case: tdv.Case, ego_xy: np.ndarray, rng) -> tuple[tuple, list[dict]]:
        """The ego's body and the other agents, as build_simulator (see the module docs)."""
        snaps = tdv.background_snapshots(case.town)
        snap = snaps[int(rng.integers(len(snaps)))]
        a0 = snap["agent_attributes"][0]
        body = (float(a0["length"]), float(a0["width"]), float(a0["rear_axis_offset"]))
        others = []
        if case.scenario is not None:
            for k, row in enumerate(case.scenario):
                rep = case.replay.get(k)
                o = {"body": (float(row[4]), float(row[5]), float(row[6])), "kind": "scenario"}
                if rep is not None:
                    track = tdv.carla_to_map_state(rep)
                    track[:, 3] = np.clip(track[:, 3], 0.0, None)
                    o.update(state=track[0], mode=ControlMode.HOST, replay=track)
                else:
                    o.update(state=tdv.carla_to_map_state(row[:4]), mode=ControlMode.MODEL)
                others.append(o)
        for st, at in zip(snap["agent_states"], snap["agent_attributes"]):
            s4 = tdv.carla_to_map_state([st["center"]["x"], st["center"]["y"], st["orientation"], st["speed"]])
            if np.linalg.norm(s4[:2] - ego_xy) > SNAPSHOT_KEEP_BEYOND:
                others.append({"body": (float(at["length"]), float(at["width"]), float(at["rear_axis_offset"])),
                               "state": s4, "mode": ControlMode.MODEL, "kind": "traffic"})
        kept = 1 + len(others)
        near = 1 + sum(1 for o in others if np.linalg.norm(o["state"][:2] - ego_xy) < FILL_RADIUS)
        fill = max(self.traffic_total - kept, int(snap["agent_density"])) - near
        if fill > 0:
            placed = np.array([ego_xy] + [o["state"][:2] for o in others], dtype=np.float64)
            added = 0
            for s in _spawns(self.map, 2 * fill + 10, int(rng.integers(2 ** 63)), ego_xy, FILL_RADIUS):
                if added >= fill:
                    break
                if math.hypot(s[0] - ego_xy[0], s[1] - ego_xy[1]) > FILL_RADIUS:
                    continue
                if np.min(np.hypot(placed[:, 0] - s[0], placed[:, 1] - s[1])) < TRAFFIC_CLEARANCE:
                    continue
                length = float(rng.uniform(4.2, 5.2))
                st = np.array([s[0], s[1], s[2], float(rng.uniform(0.0, 8.0))])
                others.append({"body": (length, float(rng.uniform(1.8, 2.1)), 0.39 * length), "state": st,
                               "mode": ControlMode.MODEL, "kind": "fill"})
                placed = np.vstack([placed, st[None, :2]])
                added += 1
        return body, others

    # -- step ----------------------------------------------------------------------

    def step(self, action):
        self._begin_step(action)
        self._scene.step()
        return self._end_step()

    def _begin_step(self, action):
        """The step up to the library's: the ego's action, the recorded
        scenario cars' states, the lights (BatchedVectorEnv steps the scenes
        of all its environments in one call between this and _end_step)."""
        sc = self._scene
        if sc is None:
            raise CitraError(Status.INVALID_ARGUMENT, "call reset() before step()", "citra.gym")
        a = np.asarray(action, dtype=np.float64).reshape(2)
        if not self.ego_model:
            sc.set_action(self.ego, float(a[0]), float(a[1]))
        self._before_library_step()

    def _end_step(self):
        """The step after the library's: reward, termination, observation, info."""
        sc = self._scene
        self.environment_steps += 1
        r = sc.agent(self.ego)
        prev = self.ego_state
        now = np.array(tuple(r.state))
        self.ego_state = now
        reward, hit = self.reward.step(prev, now)
        if hit:
            self._show_waypoint()
        infraction = bool(r.collision or r.off_road or r.red_light)
        terminated = infraction and self.terminated_at_infraction
        truncated = self.environment_steps >= self.max_environment_steps
        dist_r, psi_r, _ = self.reward.last_terms
        info = {
            "offroad": bool(r.off_road), "collision": bool(r.collision), "traffic_light_violation": bool(r.red_light),
            "is_success": self.environment_steps >= self.max_environment_steps,
            "reached_waypoint_num": self.reward.reached,
            "psi_smoothness": float(abs(prev[2] - now[2]) / 0.1), "psi_reward": psi_r, "dist_reward": dist_r,
            "speed_smoothness": float(abs(prev[3] - now[3]) / 0.1),
            "case": self.case.index, "town": self.case.town,
            "termination": ("collision" if r.collision else "offroad" if r.off_road else "traffic_light_violation")
            if infraction else "",
        }
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def _advance(self):
        """One 0.1 s step of the world once the host actions are set: the
        recorded scenario cars' states, the lights, the library's step."""
        self._before_library_step()
        self._scene.step()
        self.environment_steps += 1

    def _before_library_step(self):
        """The recorded scenario cars' states and the lights for the coming step."""
        sc = self._scene
        t = self.environment_steps
        for agent, track, body in self._replays:
            if t < len(track):
                sc.set_agent_state(agent, track[t])
            elif t == len(track):                               # the recording ended: the traffic's driver takes over
                if self._drivers is None:
                    sc.set_control_mode(agent, ControlMode.MODEL)
                else:
                    sc.set_control_mode(agent, ControlMode.HOST_ACTION)
                    self._drivers.add(agent, tuple(sc.agent(agent).state), body)
        lights = self._lights[min(t + 1, len(self._lights) - 1)] if len(self.map.light_ids) else None
        if lights is not None:
            sc.set_light_states(lights)
        if self._drivers is not None and len(self._drivers.ids):
            ids, states = sc.agent_states()
            sc.set_actions(self._drivers.ids, self._drivers.actions(ids, states, lights))

    def release_traffic_agent(self, agent_id: int) -> None:
        """Hands a traffic car to the host (citra.pettingzoo makes egos of
        them): it becomes a host-action agent that no driver steers."""
        if self._drivers is not None and np.any(self._drivers.ids == np.uint64(agent_id)):
            self._drivers.remove(agent_id)
        self._scene.set_control_mode(agent_id, ControlMode.HOST_ACTION)

    def _show_waypoint(self):
        """The ego's library waypoint is TorchDriveEnv's current target alone,
        so the waypoint plane shows exactly it (nothing after the last)."""
        w = self.reward.current
        self._scene.set_waypoints(self.ego, [] if w is None else [w])

    def _obs(self) -> dict:
        obs = ego_observation(self._scene, self.ego, self.ego_state[3], self.limits.max_speed, self._birdview)
        if self.topdown is not None:
            obs["topdown"] = self._picture(self.topdown, self.topdown_meters_per_pixel)
        return obs

    def _picture(self, size: int, meters_per_pixel: float) -> np.ndarray:
        rgba = self._scene.render_topdown(self.ego_state[:2], meters_per_pixel=meters_per_pixel, width=size,
                                          height=size)
        return np.ascontiguousarray(rgba[..., :3])

    def render(self):
        """rgb_array: a north-up colour picture around the ego (render_size
        pixels, 0.25 m/px): model agents, the ego (host), infractions, the
        ego's current waypoint, the lights."""
        if self.render_mode != "rgb_array" or self._scene is None:
            return None
        return self._picture(self.render_size, 0.25)

    def close(self):
        if self._scene is not None:
            self._scene.close()
            self._scene = None


class BatchedVectorEnv(SyncVectorEnv):
    """A vector of WaypointSuiteEnv whose scenes step in one library call
    (citra.step_scenes, citra_scene_step_many) on up to `threads` threads
    (0: one per core; 1: the calling thread, still one call), instead of one
    environment after another as SyncVectorEnv does. Everything else is
    SyncVectorEnv's: the spaces, reset, autoreset modes, infos, copies.
    Each environment's episode is exactly what it would be in a
    SyncVectorEnv with the same seeds.

        envs = citra.gym.BatchedVectorEnv(num_envs=16, split="training", threads=0)
        envs = gymnasium.make_vec("citra/WaypointSuite-v0", num_envs=16)   # the same (vector_entry_point)
        envs = citra.gym.BatchedVectorEnv([lambda: citra.gym.WaypointSuiteEnv(ego_only=True)] * 4)

    `env_fns` must make bare WaypointSuiteEnv (no wrappers: their step
    would be bypassed); without them, `num_envs` environments are made from
    the keywords. The Python side of the step (actions, rewards,
    observations) still runs one environment at a time. Needs gymnasium >=
    1.1 (SyncVectorEnv's autoreset modes)."""

    def __init__(self, env_fns=None, *, num_envs: int | None = None, threads: int = 0, copy: bool = True,
                 autoreset_mode=AutoresetMode.NEXT_STEP, **env_kwargs):
        if env_fns is None:
            if num_envs is None:
                raise ValueError("give env_fns or num_envs")
            env_fns = [lambda: WaypointSuiteEnv(**env_kwargs) for _ in range(int(num_envs))]
        elif env_kwargs:
            raise ValueError(f"environment keywords {sorted(env_kwargs)} go to env_fns' environments, not here")
        super().__init__(list(env_fns), copy=copy, autoreset_mode=autoreset_mode)
        if num_envs is not None and int(num_envs) != self.num_envs:
            raise ValueError(f"num_envs={num_envs} but {self.num_envs} env_fns")
        for e in self.envs:
            if type(e) is not WaypointSuiteEnv:
                raise TypeError(f"BatchedVectorEnv steps bare WaypointSuiteEnv; got {e!r} (wrappers and subclasses "
                                "would be bypassed: use SyncVectorEnv for them)")
        self.threads = int(threads)

    def step(self, actions):
        acts = list(iterate(self.action_space, actions))
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED:
            assert not np.any(self._autoreset_envs), f"{self._autoreset_envs=}"
        resetting = (np.asarray(self._autoreset_envs, bool) if mode == AutoresetMode.NEXT_STEP
                     else np.zeros(self.num_envs, bool))
        live = [i for i in range(self.num_envs) if not resetting[i]]
        for i in live:
            self.envs[i]._begin_step(acts[i])
        step_scenes([self.envs[i]._scene for i in live], threads=self.threads)
        infos = {}
        for i, env in enumerate(self.envs):
            if resetting[i]:
                self._env_obs[i], info = env.reset()
                self._rewards[i], self._terminations[i], self._truncations[i] = 0.0, False, False
            else:
                (self._env_obs[i], self._rewards[i], self._terminations[i], self._truncations[i],
                 info) = env._end_step()
                if mode == AutoresetMode.SAME_STEP and (self._terminations[i] or self._truncations[i]):
                    infos = self._add_info(infos, {"final_obs": self._env_obs[i], "final_info": info}, i)
                    self._env_obs[i], info = env.reset()
            infos = self._add_info(infos, info, i)
        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (deepcopy(self._observations) if self.copy else self._observations, np.copy(self._rewards),
                np.copy(self._terminations), np.copy(self._truncations), infos)


class TorchDriveEnvActions(gymnasium.ActionWrapper):
    """Takes TorchDriveEnv's actions: Box([-1, -0.3], [1, 0.3]), scaled by
    torchdrivesim's KinematicBicycle normalisation (max_acceleration 5 m/s^2,
    max_steering pi/2) and mirrored (its frame is left-handed: positive
    steering turns right), then clamped by the library into the model's
    limits as any action is."""

    def __init__(self, env: gymnasium.Env):
        super().__init__(env)
        self.action_space = spaces.Box(low=np.array([-1.0, -0.3], dtype=np.float32),
                                       high=np.array([1.0, 0.3], dtype=np.float32), dtype=np.float32)

    def action(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(2)
        return np.array([5.0 * a[0], -math.pi / 2 * a[1]])


# --- what a policy sees and gives: one definition for the env and the evaluation harness ---

def ego_observation(scene: Scene, agent_id: int, speed: float, max_speed: float, out: np.ndarray) -> dict:
    """The observation of agent `agent_id` as WaypointSuiteEnv gives it:
    its birdview rendered into `out` (then copied) and its speed clipped at
    the model's max_speed (the observation space's bound)."""
    scene.render_birdview(agent_id, out=out)
    return {"birdview": out.copy(), "speed": np.array([min(float(speed), float(max_speed))], dtype=np.float32)}


def action_from_unit(unit, limits) -> tuple[float, float]:
    """A policy's action in [-1, 1]^2 (trained behind gymnasium's
    RescaleAction(env, -1, 1), as python/examples/train_ppo.py does) in the
    library's units: the inverse map onto WaypointSuiteEnv's action box
    [-max_deceleration, max_acceleration] x [-max_steering, max_steering]
    of `limits` (a citra.ModelInfo)."""
    low = np.array([-limits.max_deceleration, -limits.max_steering], dtype=np.float64)
    high = np.array([limits.max_acceleration, limits.max_steering], dtype=np.float64)
    u = np.clip(np.asarray(unit, dtype=np.float64).reshape(2), -1.0, 1.0)
    a = low + 0.5 * (u + 1.0) * (high - low)
    return float(a[0]), float(a[1])


# --- spawns and checks through the C API --------------------------------------------------

def _lib():
    from . import _library
    return _library.library()


def _lane_direction(m, p, hint) -> float:
    """The direction of the nearest lane within 90 degrees of `hint` at p
    (the hint's own direction on a map without such a lane)."""
    h = math.atan2(hint[1], hint[0])
    pos = m.nearest_lane(float(p[0]), float(p[1]), h, math.pi / 2)
    return h if pos is None else h - pos.heading_difference


def _spawns(m, count: int, seed: int, centre, radius: float) -> np.ndarray:
    """States [n, 4] on the map's lanes within the square around centre."""
    import ctypes as C
    from . import _cdefs, _library
    lib = _lib()
    o = _cdefs.citra_spawn_options()
    o.size = C.sizeof(o)
    _library.check(lib.citra_spawn_options_default(C.byref(o)), "spawn options")
    o.count, o.seed, o.min_gap = int(count), int(seed) & (2 ** 64 - 1), TRAFFIC_CLEARANCE - 4.5
    o.use_region = True
    o.region = _cdefs.citra_bounds(centre[0] - radius, centre[1] - radius, centre[0] + radius, centre[1] + radius)
    o.speed, o.length, o.width = 0.0, 5.2, 2.1
    buf = (_cdefs.citra_agent_state * count)()
    n = C.c_size_t()
    _library.check(lib.citra_map_sample_spawns(m._handle, C.byref(o), buf, None, count, C.byref(n)), "spawns")
    return np.array([[s.x, s.y, s.heading, s.speed] for s in buf[:n.value]]).reshape(-1, 4)


def _drop_bad_traffic(m, ego_state, ego_body, others: list[dict]) -> list[dict]:
    """Drops background agents that are off road or overlap another agent at
    the start, by the library's own checks (all host-driven, one step)."""
    if not any(o["kind"] != "scenario" for o in others):
        return others
    with Scene(m) as sc:
        sc.add_agent(tuple(ego_state[:3]) + (0.0,), body=ego_body, mode=ControlMode.HOST)
        ids = [sc.add_agent(tuple(float(v) for v in o["state"][:3]) + (0.0,), body=o["body"], mode=ControlMode.HOST)
               for o in others]
        sc.step()
        reps = {r.id: r for r in sc.agents()}
    return [o for o, i in zip(others, ids) if o["kind"] == "scenario" or not (reps[i].off_road or reps[i].collision)]


def _register():
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="citra.gym:WaypointSuiteEnv",
                           vector_entry_point="citra.gym:BatchedVectorEnv")


_register()
