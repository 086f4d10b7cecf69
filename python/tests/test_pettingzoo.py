"""citra.pettingzoo: several host-action egos in one waypoint-suite scene.
PettingZoo's own parallel_api_test, the egos' spaces, routes and rewards,
the library's kinematics for every ego, removal at termination, seeding."""
import math
import warnings

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from pettingzoo.test import parallel_api_test  # noqa: E402

import citra.torchdrive as tdv  # noqa: E402
from citra.types import ControlMode  # noqa: E402
from conftest import FIXTURE_MODEL  # noqa: E402


@pytest.fixture(scope="module")
def penv(lib_available):
    from citra.pettingzoo import WaypointSuiteParallelEnv
    env = WaypointSuiteParallelEnv("validation", egos=4, model=str(FIXTURE_MODEL))
    yield env
    env.close()


def test_pettingzoos_parallel_api_test_passes(lib_available):
    from citra.pettingzoo import parallel_env
    for kw in [dict(split="validation", egos=3, model=str(FIXTURE_MODEL)),
               dict(split="training", egos=2, ego_only=True)]:
        env = parallel_env(**kw)
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # the test's complaints are warnings: none may come
            parallel_api_test(env, num_cycles=250)
        env.close()


def test_egos_are_host_action_cars_with_their_own_waypoints(penv):
    obs, infos = penv.reset(seed=2, options={"case": 3})
    assert penv.agents == ["ego_0", "ego_1", "ego_2", "ego_3"]
    assert set(obs) == set(infos) == set(penv.agents)
    sc = penv.env._scene
    ids = [penv._ids[a] for a in penv.agents]
    assert ids[0] == penv.env.ego and len(set(ids)) == 4
    reports = {r.id: r for r in sc.agents()}
    assert all(reports[i].mode == ControlMode.HOST_ACTION for i in ids)
    assert sum(r.mode == ControlMode.MODEL for r in reports.values()) > 30, "the rest is the model's traffic"
    assert infos["ego_0"]["waypoints"] == "case" and all(infos[a]["waypoints"] == "random" for a in penv.agents[1:])
    case = [c for c in tdv.load_cases("validation") if c.index == 3][0]
    assert np.allclose(penv._rewards["ego_0"].waypoints, tdv.carla_to_map_xy(case.waypoints))
    e0 = np.array(reports[ids[0]].state)[:2]
    wp = penv.env.channels.index("waypoint")
    for a in penv.agents[1:]:
        s = np.array(reports[penv._ids[a]].state)
        assert math.hypot(*(s[:2] - e0)) <= penv.ego_radius
        w = np.array(penv._rewards[a].waypoints)
        assert len(w) >= 3 and np.allclose(w[0], s[:2]) and np.linalg.norm(w[1] - s[:2]) > 3.0
        assert obs[a]["birdview"][wp].max() == 1.0, "each ego sees its own current waypoint"
        assert obs[a] in penv.observation_space(a)
    assert not np.array_equal(obs["ego_0"]["birdview"], obs["ego_1"]["birdview"])


def test_every_ego_drives_through_the_library_kinematics(penv):
    """Each ego goes where its own action takes it: braking hard stops it,
    whatever the model would have done."""
    penv.reset(seed=5, options={"case": 1})
    for _ in range(40):
        if not penv.agents:
            break
        acts = {a: np.array([-penv.env.limits.max_deceleration, 0.0], np.float32) for a in penv.agents}
        _, rewards, terms, truncs, infos = penv.step(acts)
        assert set(rewards) == set(terms) == set(infos) == set(acts)
    for a in penv.agents:
        assert penv._states[a][3] == pytest.approx(0.0, abs=1e-9), a


def test_a_terminated_ego_leaves_the_scene(penv):
    penv.reset(seed=0, options={"case": 0})
    ended = None
    for t in range(200):
        acts = {a: np.array([penv.env.limits.max_acceleration, 0.3 * (-1) ** k], np.float32)
                for k, a in enumerate(penv.agents)}
        _, rewards, terms, truncs, infos = penv.step(acts)
        done = [a for a in terms if terms[a]]
        if done:
            ended = done[0]
            break
    assert ended is not None, "full throttle and full steering leave the road or crash"
    assert infos[ended]["termination"] in ("collision", "offroad", "traffic_light_violation")
    assert ended not in penv.agents
    assert penv._ids[ended] not in {r.id for r in penv.env._scene.agents()}


def test_reset_with_a_seed_repeats_and_egos_spawn_without_traffic(penv, lib_available):
    runs = []
    for _ in range(2):
        obs, _ = penv.reset(seed=9)
        for _ in range(10):
            if penv.agents:
                obs, *_ = penv.step({a: np.array([1.0, 0.01], np.float32) for a in penv.agents})
        runs.append((sorted(penv._ids.items()), penv.state(), {a: o["birdview"] for a, o in obs.items()}))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])
    assert runs[0][2].keys() == runs[1][2].keys() and all(np.array_equal(runs[0][2][a], runs[1][2][a])
                                                          for a in runs[0][2])
    from citra.pettingzoo import WaypointSuiteParallelEnv
    env = WaypointSuiteParallelEnv("validation", egos=3, ego_only=True)
    obs, infos = env.reset(seed=1)
    assert env.agents == ["ego_0", "ego_1", "ego_2"] and env.env._scene.agent_count == 3
    assert all(infos[a]["waypoints"] == "random" for a in env.agents[1:])
    env.close()
