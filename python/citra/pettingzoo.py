"""A PettingZoo parallel environment: several ego cars of TorchDriveEnv's
waypoint suites driven by the policy, the rest of the traffic by the model.

    from citra.pettingzoo import WaypointSuiteParallelEnv

    env = WaypointSuiteParallelEnv("training", egos=4)
    obs, infos = env.reset(seed=0)                   # obs["ego_0"]["birdview"] [9, 64, 64], ["speed"] [1]
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

A scene is set up exactly as citra.gym.WaypointSuiteEnv's (one of its
environments does the reset: the case, the ego's start and body, the
snapshot, scenario and lane traffic, the lights; see that module's docs).
Then:

- "ego_0" is that environment's ego, with the case's waypoint suite.
- "ego_1" ... "ego_{egos-1}" are the model-driven traffic cars nearest to
  ego_0 (within `ego_radius` m; recorded scenario cars are never taken),
  switched to host actions (CITRA_CONTROL_MODE_HOST_ACTION). TorchDriveEnv
  has one ego per case, so each of these gets a waypoint suite of its own:
  a random drive along the lanes from where it stands
  (citra_map_route_random, seeded by the reset's seed) as long as the case's
  suite, with waypoints as far apart as the case's on average (about 15 m);
  it starts at waypoint 1 as ego_0 does. Where fewer cars qualify (or
  `ego_only`, no traffic), the rest are spawned on the lanes around ego_0
  (>= 10 m from every agent). An episode can have fewer egos than `egos`
  where the map has no room: `env.agents` lists those that drive.
- Every ego observes, is rewarded, terminates and is truncated as the
  Gymnasium environment's ego (TorchDriveEnv's definitions): its own
  birdview (its current waypoint in the "waypoint" plane) and speed; +1 when
  it moved more than the cutoff, -25 (1 - cos dpsi), +100 at its current
  waypoint; terminated at its collision (with anyone, another ego too),
  off-road or red-light violation; truncated after 200 steps. A terminated
  ego leaves `agents` and its car leaves the scene (the others drive on).
- Spaces: each agent's observation_space and action_space are those of the
  Gymnasium environment (acceleration m/s^2, steering rad).

Rewards, terminations, truncations and infos carry the agents that acted in
the step (the ones in `agents` before it); infos has TorchDriveEnv's keys
per agent, as the Gymnasium environment's.
"""
from __future__ import annotations

import ctypes as C
import functools
import math

import numpy as np
from pettingzoo import ParallelEnv

from . import _cdefs, _library
from . import gym as cgym
from .errors import Status
from .types import ControlMode


def _route_random(m, pose, length: float, seed: int, spacing: float) -> np.ndarray:
    """citra_map_route_random's waypoints [n, 2] (empty when there is no lane)."""
    lib = _library.library()
    p = _cdefs.citra_pose(float(pose[0]), float(pose[1]), float(pose[2]))
    n = C.c_size_t()
    st = lib.citra_map_route_random(m._handle, C.byref(p), float(length), int(seed) & (2 ** 64 - 1), float(spacing),
                                    None, 0, C.byref(n))
    if st == Status.NOT_FOUND:
        return np.zeros((0, 2))
    if st not in (Status.OK, Status.BUFFER_TOO_SMALL):
        _library.check(st, "route")
    buf = (_cdefs.citra_point * max(n.value, 1))()
    _library.check(lib.citra_map_route_random(m._handle, C.byref(p), float(length), int(seed) & (2 ** 64 - 1),
                                              float(spacing), buf, n.value, C.byref(n)), "route")
    return np.array([[q.x, q.y] for q in buf[:n.value]]).reshape(-1, 2)


class WaypointSuiteParallelEnv(ParallelEnv):
    """Several egos of TorchDriveEnv's waypoint suites in one scene (see the
    module docs). egos: how many the policy drives; ego_radius: how far from
    ego_0 the others are taken (m); every other keyword is
    citra.gym.WaypointSuiteEnv's (split, cases, model, ego_only, traffic_total,
    max_environment_steps, the reward's terms, terminated_at_infraction,
    render_mode, topdown, ...)."""

    metadata = {"name": "citra_waypoint_suite_v0", "render_modes": ["rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, split: str = "training", *, egos: int = 4, ego_radius: float = 60.0, **kwargs):
        if int(egos) < 1:
            raise ValueError("egos: at least 1")
        self.env = cgym.WaypointSuiteEnv(split, **kwargs)
        self.render_mode = self.env.render_mode
        self.n_egos = int(egos)
        self.ego_radius = float(ego_radius)
        self.possible_agents = [f"ego_{k}" for k in range(self.n_egos)]
        self.agents: list[str] = []
        # one space object per agent (PettingZoo seeds them one by one)
        self._obs_spaces = {a: _copy_space(self.env.observation_space) for a in self.possible_agents}
        self._act_spaces = {a: _copy_space(self.env.action_space) for a in self.possible_agents}
        self._ids: dict[str, int] = {}
        self._rewards: dict[str, object] = {}
        self._states: dict[str, np.ndarray] = {}

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_spaces[agent]

    # -- reset -------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        """options: {"case": index} as the Gymnasium environment's."""
        e = self.env
        opts = {k: v for k, v in (options or {}).items() if k == "case"}
        _, info0 = e.reset(seed=seed, options=opts)
        if seed is not None:
            for k, a in enumerate(self.possible_agents):
                self._act_spaces[a].seed(seed + 1 + k)
                self._obs_spaces[a].seed(seed + 1 + k)
        rng = e.np_random
        sc, m = e._scene, e.map
        wps = e.waypoints
        gaps = np.linalg.norm(np.diff(wps, axis=0), axis=1)
        length, spacing = max(float(gaps.sum()), 30.0), max(float(gaps.mean()), 5.0)
        ego0 = e.ego_state[:2]

        self._ids = {"ego_0": e.ego}
        self._rewards = {"ego_0": e.reward}
        self._states = {"ego_0": e.ego_state.copy()}
        routes = {"ego_0": "case"}
        reports = {r.id: r for r in sc.agents()}

        def take(agent_id: int, state) -> bool:
            pts = _route_random(m, state[:3], length, int(rng.integers(2 ** 63)), spacing)
            pts = pts[np.hypot(pts[:, 0] - state[0], pts[:, 1] - state[1]) > 3.0] if len(pts) else pts
            if len(pts) < 1:
                return False
            name = f"ego_{len(self._ids)}"
            e.release_traffic_agent(agent_id)
            self._ids[name] = agent_id
            self._rewards[name] = cgym.tdv.TDEReward(np.vstack([np.asarray(state[:2])[None], pts]),
                                                      **e.reward_config)
            self._states[name] = np.array(state, dtype=np.float64)
            routes[name] = "random"
            return True

        # the model's cars nearest to ego_0
        cands = []
        for o in getattr(e, "others", []):
            if not o.get("traffic") or o.get("id") not in reports:
                continue
            s = tuple(reports[o["id"]].state)
            d = math.hypot(s[0] - ego0[0], s[1] - ego0[1])
            if d <= self.ego_radius:
                cands.append((d, o["id"], s))
        for _, i, s in sorted(cands):
            if len(self._ids) >= self.n_egos:
                break
            take(i, s)
        # spawned ones where the traffic has too few
        if len(self._ids) < self.n_egos:
            placed = np.array([tuple(r.state)[:2] for r in sc.agents()]).reshape(-1, 2)
            need = self.n_egos - len(self._ids)
            for s in cgym._spawns(m, 4 * need + 10, int(rng.integers(2 ** 63)), ego0, self.ego_radius):
                if len(self._ids) >= self.n_egos:
                    break
                if math.hypot(s[0] - ego0[0], s[1] - ego0[1]) > self.ego_radius:
                    continue
                if len(placed) and np.min(np.hypot(placed[:, 0] - s[0], placed[:, 1] - s[1])) < cgym.TRAFFIC_CLEARANCE:
                    continue
                length_b = float(rng.uniform(4.2, 5.2))
                st = (float(s[0]), float(s[1]), float(s[2]), float(rng.uniform(0.0, 8.0)))
                i = sc.add_agent(st, body=(length_b, float(rng.uniform(1.8, 2.1)), 0.39 * length_b),
                                 mode=ControlMode.HOST_ACTION)
                if take(i, st):
                    placed = np.vstack([placed, np.array(st[:2])[None]])
                else:
                    sc.remove_agent(i)
        self.agents = [a for a in self.possible_agents if a in self._ids]
        for a in self.agents:
            self._show_waypoint(a)
        obs = self._observe(self.agents)
        infos = {a: {"case": info0["case"], "town": info0["town"], "agents": sc.agent_count,
                     "waypoints": routes[a], "id": self._ids[a]} for a in self.agents}
        return obs, infos

    # -- step --------------------------------------------------------------------

    def step(self, actions: dict):
        e = self.env
        sc = e._scene
        if sc is None or not self.agents:
            raise RuntimeError("call reset() before step(), and again when no agents are left")
        acting = list(self.agents)
        acts = np.zeros((len(acting), 2))
        for k, a in enumerate(acting):
            if actions.get(a) is not None:      # an agent without an action this step: zero (coasting straight)
                acts[k] = np.asarray(actions[a], dtype=np.float64).reshape(2)
        sc.set_actions([self._ids[a] for a in acting], acts)
        e._advance()
        truncated = e.environment_steps >= e.max_environment_steps
        rewards, terms, truncs, infos = {}, {}, {}, {}
        for a in acting:
            r = sc.agent(self._ids[a])
            prev, now = self._states[a], np.array(tuple(r.state))
            self._states[a] = now
            rw = self._rewards[a]
            reward, hit = rw.step(prev, now)
            if hit:
                self._show_waypoint(a)
            infraction = bool(r.collision or r.off_road or r.red_light)
            dist_r, psi_r, _ = rw.last_terms
            rewards[a] = float(reward)
            terms[a] = infraction and e.terminated_at_infraction
            truncs[a] = bool(truncated)
            infos[a] = {
                "offroad": bool(r.off_road), "collision": bool(r.collision),
                "traffic_light_violation": bool(r.red_light), "is_success": bool(truncated),
                "reached_waypoint_num": rw.reached, "psi_smoothness": float(abs(prev[2] - now[2]) / 0.1),
                "psi_reward": psi_r, "dist_reward": dist_r, "speed_smoothness": float(abs(prev[3] - now[3]) / 0.1),
                "case": e.case.index, "town": e.case.town,
                "termination": ("collision" if r.collision else "offroad" if r.off_road else
                                "traffic_light_violation") if infraction else "",
            }
        obs = self._observe(acting)
        for a in acting:
            if terms[a] and not truncs[a]:
                sc.remove_agent(self._ids[a])       # a crashed ego leaves the road
        self.agents = [a for a in acting if not (terms[a] or truncs[a])]
        e.ego_state = self._states["ego_0"]
        return obs, rewards, terms, truncs, infos

    def _show_waypoint(self, agent: str):
        w = self._rewards[agent].current
        self.env._scene.set_waypoints(self._ids[agent], [] if w is None else [w])

    def _observe(self, agents) -> dict:
        e = self.env
        if not agents:
            return {}
        views = e._scene.render_birdviews([self._ids[a] for a in agents])
        out = {}
        for k, a in enumerate(agents):
            o = {"birdview": np.ascontiguousarray(views[k], dtype=np.float32),
                 "speed": np.array([min(self._states[a][3], float(e.limits.max_speed))], dtype=np.float32)}
            if e.topdown is not None:
                rgba = e._scene.render_topdown(self._states[a][:2], meters_per_pixel=e.topdown_meters_per_pixel,
                                               width=e.topdown, height=e.topdown)
                o["topdown"] = np.ascontiguousarray(rgba[..., :3])
            out[a] = o
        return out

    def render(self):
        """rgb_array: a north-up picture around ego_0's start region (the
        Gymnasium environment's render, centred on ego_0's last state)."""
        return self.env.render()

    def close(self):
        self.env.close()

    def state(self) -> np.ndarray:
        """Every agent's [x, y, heading, speed] in the scene, id order."""
        _, states = self.env._scene.agent_states()
        return np.array(states)


def _copy_space(space):
    import copy
    return copy.deepcopy(space)


def parallel_env(**kwargs) -> WaypointSuiteParallelEnv:
    """PettingZoo's constructor convention: citra.pettingzoo.parallel_env(split=..., egos=...)."""
    return WaypointSuiteParallelEnv(**kwargs)
