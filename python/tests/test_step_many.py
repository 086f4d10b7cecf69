"""citra.step_scenes (citra_scene_step_many) and citra.gym.BatchedVectorEnv:
many scenes stepped in one library call across threads give exactly what
stepping them one by one gives; bad lists are refused whole; a failing
scene is reported in its own status."""
import warnings

import gymnasium as gym
import numpy as np
import pytest

import citra
import citra.gym as cg
from citra import CitraError, ControlMode, Status
from conftest import FIXTURE_MODEL

HOST = ControlMode.HOST


def _scene(junction, model, seed):
    sc = citra.Scene(junction, model, seed=seed)
    for k in range(4):
        a = sc.add_agent((10.0 + 9.0 * k + seed % 3, 58.4, 0.0, 3.0 + k))
        if k == 1:
            sc.set_target_speed(a, 7.0)
        if k == 2:
            sc.set_waypoints(a, [(62.0, 80.0)])
    ego = sc.add_agent((61.6, 20.0, np.pi / 2, 5.0), mode=ControlMode.HOST_ACTION)
    sc.set_action(ego, 0.4, 0.02)
    sc.run_light_programs(True)
    return sc


def _trace(sc):
    reps = sc.agent_reports()
    out = [reps[f].tobytes() for f in reps.dtype.names]     # field by field: no padding bytes
    out += [sc.get_recurrent_state(int(i)).tobytes() for i, m in zip(reps["id"], reps["mode"]) if m == ControlMode.MODEL]
    out += [repr(sc.events())]
    return out


def test_one_call_matches_stepping_one_by_one(junction, fixture_model):
    seeds = [3, 4, 5, 6, 7]
    alone = []
    for s in seeds:
        with _scene(junction, fixture_model, s) as sc:
            t = []
            for _ in range(20):
                sc.step()
                t += _trace(sc)
            alone.append(t)
    assert alone[0] != alone[1]
    for threads in (0, 1, 3):
        scenes = [_scene(junction, fixture_model, s) for s in seeds]
        traces = [[] for _ in seeds]
        for _ in range(20):
            citra.step_scenes(scenes, threads=threads)
            for t, sc in zip(traces, scenes):
                t += _trace(sc)
        assert traces == alone, f"threads={threads}"
        assert all(sc.steps == 20 for sc in scenes)
        for sc in scenes:
            sc.close()
    citra.step_scenes([])                                   # nothing to do


def test_bad_lists_are_refused_whole(junction, fixture_model):
    a, b = _scene(junction, fixture_model, 1), _scene(junction, fixture_model, 2)
    closed = _scene(junction, fixture_model, 3)
    closed.close()
    for scenes, threads, status, says in [([a, b, a], 0, Status.INVALID_ARGUMENT, "scenes[2] is scenes[0] again"),
                                          ([a, b], 5000, Status.INVALID_ARGUMENT, "at most 1024"),
                                          ([a, b], -1, Status.INVALID_ARGUMENT, "at most 1024")]:
        with pytest.raises(CitraError) as e:
            citra.step_scenes(scenes, threads=threads)
        assert e.value.status == status and says in e.value.message, e.value
        assert e.value.statuses == [status] * len(scenes)
    with pytest.raises(CitraError) as e:
        citra.step_scenes([a, closed])                      # refused before the library is called
    assert e.value.status == Status.INVALID_HANDLE
    assert a.steps == b.steps == 0
    a.close()
    b.close()


def test_a_failing_scene_gets_its_own_status_and_the_others_step(junction, fixture_model):
    bare = citra.Scene(junction, raster=citra.Raster(16, 16, 1.0, 8.0, 8.0, ("drivable_area", "ego")))
    bare.add_agent((30.0, 58.4, 0.0, 0.0))                  # model-driven, and no model: NO_MODEL
    good = [_scene(junction, fixture_model, s) for s in (8, 9)]
    with pytest.raises(CitraError) as e:
        citra.step_scenes([good[0], bare, good[1]], threads=2)
    assert e.value.status == Status.NO_MODEL and e.value.message.startswith("scenes[1]: ")
    assert e.value.statuses == [Status.OK, Status.NO_MODEL, Status.OK]
    assert [sc.steps for sc in (good[0], bare, good[1])] == [1, 0, 1]
    for sc in good + [bare]:
        sc.close()


def _rollout(envs, steps, seed):
    obs, info = envs.reset(seed=seed)
    out = [obs["birdview"].copy(), obs["speed"].copy()]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        act = rng.uniform(envs.action_space.low, envs.action_space.high).astype(np.float32)
        obs, r, term, trunc, info = envs.step(act)
        out += [obs["birdview"].copy(), obs["speed"].copy(), r, term, trunc, np.asarray(info["reached_waypoint_num"])]
    envs.close()
    return out


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP])
def test_batched_vector_env_matches_sync_vector_env(lib_available, mode):
    # Short episodes (12 steps) so that autoreset runs inside the 20 steps.
    kw = dict(split="validation", model=str(FIXTURE_MODEL), max_environment_steps=12)
    sync = gym.vector.SyncVectorEnv([lambda: cg.WaypointSuiteEnv(**kw) for _ in range(3)], autoreset_mode=mode)
    batched = cg.BatchedVectorEnv(num_envs=3, threads=2, autoreset_mode=mode, **kw)
    assert batched.single_action_space == sync.single_action_space
    a, b = _rollout(sync, 20, seed=21), _rollout(batched, 20, seed=21)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        assert np.array_equal(x, y), f"item {k} differs"


def test_batched_vector_env_is_make_vecs_and_refuses_wrappers(lib_available):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec(cg.ENV_ID, num_envs=2, split="training", ego_only=True)
    assert isinstance(envs, cg.BatchedVectorEnv) and envs.num_envs == 2
    obs, _ = envs.reset(seed=0)
    for _ in range(3):
        obs, r, term, trunc, info = envs.step(np.zeros((2, 2), np.float32))
    assert obs["birdview"].shape[0] == 2 and np.isfinite(r).all()
    envs.close()
    with pytest.raises(TypeError):
        cg.BatchedVectorEnv([lambda: cg.TorchDriveEnvActions(cg.WaypointSuiteEnv("training", ego_only=True))])
