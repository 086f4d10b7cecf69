"""citra.gym: TorchDriveEnv's waypoint suites on the library. The env
checker, vector envs, a short rollout, and the reward, waypoint bookkeeping,
termination and episode length checked against TorchDriveEnv's own code
(its gym_env.py, read from the torchdriveenv==0.1.1 wheel and run on a
stand-in simulator that reports our episode's states and infractions)."""
import ast
import math
import os
import types
import warnings
import zipfile
from typing import Dict, List, Optional

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import citra
import citra.gym as cg
import citra.torchdrive as tdv
from conftest import FIXTURE_MODEL

# The checker recommends [-1, 1] action boxes; ours are physical units (wrap in
# gymnasium.wrappers.RescaleAction for that). Every other warning is an error.
NORMALISED_HINT = ".*symmetric and normalized space.*"


@pytest.fixture(scope="module")
def fixture_env(lib_available):
    """Validation cases with the fixture model as traffic (its behaviour does
    not change when the shipped model is retrained)."""
    env = cg.WaypointSuiteEnv("validation", model=str(FIXTURE_MODEL))
    yield env
    env.close()


def test_the_env_checker_passes(lib_available):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NORMALISED_HINT)
        for kw in [dict(split="validation", render_mode="rgb_array", topdown=48, model=str(FIXTURE_MODEL)),
                   dict(split="training", ego_only=True),
                   dict(split="validation", traffic="rules", model=str(FIXTURE_MODEL))]:
            env = gym.make(cg.ENV_ID, **kw)
            check_env(env.unwrapped)
            env.close()


def test_cases_come_from_the_wheel_in_allowed_towns_only(lib_available):
    train, val = tdv.load_cases("training"), tdv.load_cases("validation")
    assert len(val) == 5 and [c.town for c in val] == ["Town07", "Town07", "Town03", "Town03", "Town01"]
    assert 0 < len(train) < 100 and {c.town for c in train} <= set(tdv.TOWNS)
    with zipfile.ZipFile(tdv.fetch_wheel(tdv.TDE_PACKAGE)) as z:
        import yaml
        raw = yaml.safe_load(z.read("torchdriveenv/data/training_cases.yml"))
    kept = [k for k, t in enumerate(raw["locations"]) if t in tdv.TOWNS]
    assert [c.index for c in train] == kept
    assert all(np.array_equal(c.waypoints, raw["waypoint_suite"][c.index]) for c in train)
    with pytest.raises(ValueError):
        cg.WaypointSuiteEnv("training", cases=[k for k in range(len(raw["locations"])) if k not in kept][:1])
    with pytest.raises(ValueError):
        tdv.check_town("Town05")


def test_spaces_and_a_short_rollout_with_the_default_model(lib_available):
    env = gym.make(cg.ENV_ID, split="validation")
    u = env.unwrapped
    info = citra.Model.default().info
    assert u.channels == tuple(info.raster.channels) and set(u.channels) <= set(cg.CHANNELS)
    assert np.allclose(env.action_space.low, [-info.max_deceleration, -info.max_steering])
    assert np.allclose(env.action_space.high, [info.max_acceleration, info.max_steering])
    obs, rinfo = env.reset(seed=3, options={"case": 3})
    assert rinfo["case"] == 3 and rinfo["town"] == "Town03" and rinfo["agents"] > 50, rinfo
    assert obs["birdview"].shape == info.raster.shape and obs["birdview"].dtype == np.float32
    wp = u.channels.index("waypoint")
    assert obs["birdview"][wp].max() == 1.0, "the current waypoint is drawn"
    assert obs["birdview"][u.channels.index("other_agents")].max() > 0, "traffic around the roundabout"
    traffic = [a for a in u._scene.agents() if a.id != u.ego]
    start = {a.id: a.state for a in traffic}
    for t in range(10):
        obs, r, term, trunc, inf = env.step(np.array([0.5, 0.0], np.float32))
        assert obs in env.observation_space and isinstance(r, float)
        if term:
            break
    moved = sum(math.hypot(a.state.x - start[a.id].x, a.state.y - start[a.id].y) > 0.5
                for a in u._scene.agents() if a.id in start)
    assert moved > len(start) / 3, "the model drives the traffic"
    assert {"offroad", "collision", "traffic_light_violation", "is_success", "reached_waypoint_num",
            "psi_smoothness", "psi_reward", "dist_reward", "speed_smoothness"} <= set(inf)
    env.close()


def test_reset_with_a_seed_repeats_the_episode(fixture_env):
    runs = []
    for _ in range(2):
        obs, info = fixture_env.reset(seed=11)
        states = [fixture_env.ego_state.copy()]
        for t in range(15):
            obs, r, term, trunc, inf = fixture_env.step(np.array([1.0, 0.02 * (t % 3 - 1)], np.float32))
            states.append(fixture_env.ego_state.copy())
            if term:
                break
        others = sorted((a.id, tuple(a.state)) for a in fixture_env._scene.agents())
        runs.append((info, np.array(states), others, obs["birdview"]))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2] and np.array_equal(runs[0][3], runs[1][3])


def test_vector_envs_step_in_lockstep(lib_available):
    fns = [lambda: cg.WaypointSuiteEnv("training", ego_only=True) for _ in range(4)]
    envs = gym.vector.SyncVectorEnv(fns)
    obs, info = envs.reset(seed=5)
    assert obs["birdview"].shape == (4,) + citra.Model.default().info.raster.shape
    for _ in range(30):
        obs, r, term, trunc, info = envs.step(envs.action_space.sample())
        assert r.shape == (4,) and obs["speed"].shape == (4, 1)
    envs.close()
    # In worker processes too (spawned: each loads the library and the model itself).
    envs = gym.vector.AsyncVectorEnv([lambda: cg.WaypointSuiteEnv("validation", cases=[3]) for _ in range(2)],
                                     context="spawn")
    obs, info = envs.reset(seed=1)
    assert list(info["case"]) == [3, 3] and all(info["agents"] > 50)
    for _ in range(3):
        obs, r, term, trunc, info = envs.step(np.zeros((2, 2), np.float32))
    assert obs["birdview"].shape[0] == 2 and np.isfinite(r).all()
    envs.close()


def test_with_ego_model_the_model_drives_the_ego_to_its_waypoint(lib_available):
    """Control-ITRA's own row (python/examples/train_ppo.py): the ego is a
    model agent shown its current waypoint, the action is ignored."""
    runs = []
    for action in ([0.0, 0.0], [-8.0, 0.5]):
        env = cg.WaypointSuiteEnv("validation", model=str(FIXTURE_MODEL), ego_model=True)
        env.reset(seed=2, options={"case": 4})
        assert env._scene.agent(env.ego).mode == citra.ControlMode.MODEL
        states = []
        for _ in range(20):
            obs, r, term, trunc, info = env.step(np.array(action, np.float32))
            states.append(env.ego_state.copy())
            if term:
                break
        assert env._scene.agent(env.ego).waypoints_total == 1, "its current waypoint, as the plane shows"
        runs.append(np.array(states))
        env.close()
    assert np.array_equal(runs[0], runs[1]), "the action does not matter"
    assert np.hypot(*(runs[0][-1, :2] - runs[0][0, :2])) > 5.0


def test_the_ego_drives_through_the_library_kinematics(fixture_env):
    obs, _ = fixture_env.reset(seed=4, options={"case": 4})
    limits = fixture_env.limits
    s = fixture_env.ego_state.copy()
    lr = fixture_env.agent_bodies[0][2]
    for a in [(1.0, 0.0), (9.0, 0.1), (-1.0, -0.9)]:
        fixture_env.step(np.array(a, np.float32))
        acc = min(max(a[0], -limits.max_deceleration), limits.max_acceleration)
        st = min(max(a[1], -limits.max_steering), limits.max_steering)
        v = min(max(s[3] + acc * 0.1, 0.0), limits.max_speed)
        s = np.array([s[0] + v * math.cos(s[2] + st) * 0.1, s[1] + v * math.sin(s[2] + st) * 0.1,
                      s[2] + v / lr * math.sin(st) * 0.1, v])
        assert np.allclose(fixture_env.ego_state, s, atol=1e-9)
        assert obs["speed"].dtype == np.float32
    wrapped = cg.TorchDriveEnvActions(fixture_env)
    assert np.allclose(wrapped.action([1.0, 0.3]), [5.0, -0.3 * math.pi / 2])


# --- TorchDriveEnv's own definitions, run on our episodes ---------------------------------

class _T:
    """A stand-in for the torch tensors TorchDriveEnv's methods touch."""

    def __init__(self, v):
        self.v = np.asarray(v, dtype=np.float64)

    def __getitem__(self, k):
        return _T(self.v[k])

    def __float__(self):
        return float(self.v.reshape(-1)[0])

    def __iter__(self):
        return iter([_T(x) for x in self.v])

    def __len__(self):
        return len(self.v)

    def _o(self, o):
        return o.v if isinstance(o, _T) else o

    def __sub__(self, o):
        return _T(self.v - self._o(o))

    def __rsub__(self, o):
        return _T(self._o(o) - self.v)

    def __truediv__(self, o):
        return _T(self.v / self._o(o))

    def __iadd__(self, o):
        return _T(self.v + self._o(o))

    def __gt__(self, o):
        return _T(self.v > self._o(o))

    def __bool__(self):
        return bool(self.v.any())

    def __or__(self, o):
        return _T(np.logical_or(self.v, self._o(o)))

    def item(self):
        return self.v.reshape(-1)[0].item()

    def norm(self, p=2):
        return _T(np.linalg.norm(self.v.reshape(-1), ord=p))


class _Sim:
    """What TorchDriveEnv's WaypointSuiteEnv asks its simulator, answered
    from a recorded episode (CARLA frame, states of the ego alone: IAIWrapper
    exposes the non-NPC agents)."""

    def __init__(self, states, flags):
        self.states, self.flags, self.t = states, flags, 0

    def get_state(self):
        return _T(self.states[self.t][None, None, :])

    def step(self, action):
        self.t += 1

    def _flag(self, k):
        return _T([[self.flags[self.t - 1][k] if self.t else 0.0]])

    def compute_offroad(self):
        return self._flag(0)

    def compute_collision(self):
        return self._flag(1)

    def compute_traffic_lights_violations(self):
        return self._flag(2)

    def render_egocentric(self):
        return types.SimpleNamespace(cpu=lambda: types.SimpleNamespace(numpy=lambda: np.zeros((1, 3, 2, 2))))


@pytest.fixture(scope="module")
def tde(lib_available):
    """TorchDriveEnv's GymEnv and WaypointSuiteEnv classes and EnvConfig
    defaults, from the wheel's gym_env.py (torch stood in for by _T)."""
    with zipfile.ZipFile(tdv.fetch_wheel(tdv.TDE_PACKAGE)) as z:
        src = z.read("torchdriveenv/gym_env.py").decode()
    tree = ast.parse(src)
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    defaults = {}
    for st in classes["EnvConfig"].body:
        if isinstance(st, ast.AnnAssign) and st.value is not None:
            try:
                defaults[st.target.id] = ast.literal_eval(st.value)
            except ValueError:
                pass
    torch = types.SimpleNamespace(zeros_like=lambda x: _T(np.zeros_like(x.v)), is_tensor=lambda x: isinstance(x, _T))
    ns = {"gym": types.SimpleNamespace(Env=object), "np": np, "math": math, "torch": torch, "Optional": Optional,
          "List": List, "Dict": Dict, "EnvConfig": object, "SimulatorInterface": object, "WaypointSuite": object}
    mod = ast.Module(body=[classes["GymEnv"], classes["WaypointSuiteEnv"]], type_ignores=[])
    exec(compile(mod, "torchdriveenv/gym_env.py", "exec"), ns)
    return ns["WaypointSuiteEnv"], defaults


def _replay_in_tde(cls, defaults, case, states, flags):
    """TorchDriveEnv's step, reward, termination, truncation and bookkeeping
    on our episode: (reward, terminated, truncated, reached, target index) per step."""
    env = object.__new__(cls)
    env.config = types.SimpleNamespace(**{k: defaults[k] for k in ["waypoint_bonus", "heading_penalty",
                                                                     "distance_bonus", "distance_cutoff",
                                                                     "terminated_at_infraction"]})
    env.max_environment_steps = defaults["max_environment_steps"]
    env.simulator = _Sim(states, flags)
    env.waypoints = case.waypoints.tolist()
    env.current_target_idx = 1
    env.current_target = env.waypoints[1]
    env.reached_waypoint_num = 0
    env.environment_steps = 0
    env.current_action = None
    out = []
    for _ in range(len(states) - 1):
        _, r, term, trunc, info = env.step(np.zeros(2))
        out.append((r, bool(term), bool(trunc), info["reached_waypoint_num"], env.current_target_idx))
    return out


def _episode(env, seed, case, policy, steps=None):
    """Our episode: CARLA-frame ego states, infraction flags and our results."""
    obs, _ = env.reset(seed=seed, options={"case": case})
    states = [tdv.map_to_carla_state(env.ego_state)]
    flags, ours = [], []
    t = 0
    while True:
        obs, r, term, trunc, info = env.step(np.asarray(policy(t, env), np.float32))
        states.append(tdv.map_to_carla_state(env.ego_state))
        flags.append((float(info["offroad"]), float(info["collision"]), float(info["traffic_light_violation"])))
        ours.append((r, term, trunc, info["reached_waypoint_num"], env.reward.idx))
        t += 1
        if term or trunc or (steps and t >= steps):
            return np.array(states), flags, ours, info


def _compare(tde, env, case_index, states, flags, ours):
    cls, defaults = tde
    case = [c for c in env.cases if c.index == case_index][0]
    theirs = _replay_in_tde(cls, defaults, case, states, flags)
    assert len(theirs) == len(ours)
    for t, (a, b) in enumerate(zip(ours, theirs)):
        assert math.isclose(a[0], b[0], abs_tol=1e-9), (t, a, b)
        assert a[1:] == b[1:], (t, a, b)


def test_the_defaults_are_torchdriveenvs(tde):
    _, d = tde
    env = cg.WaypointSuiteEnv("validation", ego_only=True)
    assert env.max_environment_steps == d["max_environment_steps"] == 200
    assert env.reward_config == {k: d[k] for k in ["waypoint_bonus", "heading_penalty", "distance_bonus",
                                                     "distance_cutoff"]}
    assert env.terminated_at_infraction == d["terminated_at_infraction"]


def test_waypoints_reward_and_truncation_match_torchdriveenv(tde, lib_available):
    env = cg.WaypointSuiteEnv("training", ego_only=True)
    # A pursuit of the current waypoint, slow enough to stay on road on a
    # straight start, until the suite ends: waypoint bonuses, distance and
    # heading terms, and (braking once done) the 200-step truncation.
    def pursue(t, e):
        w = e.reward.current
        if w is None:
            return (-8.0, 0.0)
        x, y, h, v = e.ego_state
        err = (math.atan2(w[1] - y, w[0] - x) - h + math.pi) % (2 * math.pi) - math.pi
        return (np.clip(4.0 - v, -8, 4), float(np.clip(0.6 * err, -0.5, 0.5)))
    found = {"waypoints": False, "truncated": False}
    for seed in range(40):
        case = env.cases[seed % len(env.cases)].index
        states, flags, ours, info = _episode(env, seed, case, pursue)
        _compare(tde, env, case, states, flags, ours)
        found["waypoints"] |= info["reached_waypoint_num"] >= 2
        if ours[-1][2] and not ours[-1][1]:
            found["truncated"] = True
            assert len(ours) == 200 and info["is_success"]
        if all(found.values()):
            break
    assert all(found.values()), found


@pytest.mark.parametrize("what,case,policy", [
    ("offroad", 4, lambda t, e: (2.0, 0.5)),                   # steer hard left off the road
    ("collision", 1, lambda t, e: (1.0, 0.0)),                 # straight into the parked car (replayed)
    ("traffic_light_violation", 4, lambda t, e: (0.0, 0.0)),   # Traffic-Lights: keep going through red
])
def test_each_infraction_terminates_as_in_torchdriveenv(tde, fixture_env, what, case, policy):
    for seed in range(12):
        states, flags, ours, info = _episode(fixture_env, seed, case, policy)
        _compare(tde, fixture_env, case, states, flags, ours)
        if info["termination"] == what:
            assert ours[-1][1] and info[what]
            return
    pytest.fail(f"no episode of case {case} ended by {what}")


def test_lights_follow_torchdrivesims_controller(lib_available):
    m = tdv.load_town("Town01")
    f = tdv.town_files("Town01")
    ctl = tdv.LightProgram(m, f.stoplines, f.controller)
    assert len(ctl.unmatched) <= 1
    s = ctl.states(401, np.random.default_rng(0))
    assert s.shape == (401, len(m.light_ids))
    assert set(np.unique(s)) <= {int(citra.LightState.OFF), int(citra.LightState.RED), int(citra.LightState.YELLOW),
                                 int(citra.LightState.GREEN)}
    # Phases change on whole seconds (durations are whole seconds) and every matched light runs its cycle.
    changes = np.nonzero((s[1:] != s[:-1]).any(axis=1))[0] + 1
    assert len(changes) > 5 and all(k % 10 == 0 for k in changes), changes
    assert all(len(np.unique(s[:, j])) >= 2 for j in range(len(m.light_ids)) if j not in ctl.unmatched)
    # The environment draws its phases from its seed and ticks before each
    # step, as TorchDriveEnv's IAIWrapper: the step t runs with row t + 1.
    env = cg.WaypointSuiteEnv("validation", ego_only=True, cases=[4])
    env.reset(seed=2)
    again = cg.WaypointSuiteEnv("validation", ego_only=True, cases=[4])
    again.reset(seed=2)
    assert np.array_equal(env._lights, again._lights) and env._lights.shape[0] == env.max_environment_steps + 1
    sent = []
    set_states = env._scene.set_light_states
    env._scene.set_light_states = lambda states: (sent.append(np.array(states)), set_states(states))[1]
    for t in range(30):
        env.step(np.zeros(2, np.float32))
    assert all(np.array_equal(sent[t], env._lights[t + 1]) for t in range(30))


def test_the_benchmark_runs(tmp_path, lib_available):
    import json
    import subprocess
    import sys
    from conftest import REPO
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, str(REPO / "python" / "examples" / "bench_gym.py"), "--envs", "1", "2",
                        "--steps", "5", "--split", "validation", "--traffic", "model", "rules", "--json", str(out)],
                       capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=str(REPO / "python"), CITRA_CACHE=str(tdv.cache_dir())))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["meta"]["model"] == citra.Model.default().variant
    assert [(x["envs"], x["traffic"]) for x in res["results"]] == [(1, "model"), (1, "rules"), (2, "model"), (2, "rules")]
    assert all(x["env_steps_per_s_cpu"] > 0 for x in res["results"])
    assert all(x["mean_agents_per_env"] > 10 for x in res["results"]), "traffic"
