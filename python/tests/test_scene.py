"""Scenes: agents, conditions, lights, reports, numpy batches written into
caller arrays, pictures, recurrent state; failed calls change nothing."""
import math

import numpy as np
import pytest

import citra
from citra import CitraError, ControlMode, LightState, Status

HOST = ControlMode.HOST
EAST = (20.0, 58.4, 0.0, 5.0)          # the eastbound lane of tiny.net.xml, before the junction


@pytest.fixture
def scene(junction, fixture_model):
    with citra.Scene(junction, fixture_model, seed=3) as sc:
        yield sc


def test_a_model_agent_follows_its_target_speed_and_waypoints(scene):
    a = scene.add_agent(EAST)
    scene.set_target_speed(a, 8.0)
    scene.set_waypoints(a, [(30.0, 58.4), (40.0, 58.4)])
    for _ in range(30):
        scene.step()
    r = scene.agent(a)
    assert isinstance(r, citra.AgentReport) and r.id == a and r.mode == ControlMode.MODEL
    assert r.has_target_speed and r.target_speed == 8.0 and r.target_speed_ever_reached
    assert r.waypoints_total == 2 and r.waypoints_reached == 2
    assert r.state.x > 40.0 and abs(r.state.y - 58.4) < 1.0 and not r.off_road
    assert scene.steps == 30 and scene.agent_count == 1
    scene.clear_target_speed(a)
    scene.set_waypoints(a, [])
    scene.step()
    r = scene.agent(a)
    assert not r.has_target_speed and r.waypoints_total == 0


def test_batch_states_round_trip_through_numpy(junction):
    with citra.Scene(junction) as sc:
        ids = np.array([sc.add_agent((10.0 * k, 58.4, 0.0, 0.0), mode=HOST) for k in range(1, 5)], dtype=np.uint64)
        want = np.array([[10.0 * k, 61.6, math.pi, 3.0 + k] for k in range(4)])
        sc.set_agent_states(ids, want)
        got_ids, got = sc.agent_states()
        assert got_ids.tolist() == ids.tolist() and np.array_equal(got, want)
        assert got.dtype == np.float64 and got.shape == (4, 4)
        reports = sc.agent_reports()
        assert reports.dtype == citra.REPORT_DTYPE and np.array_equal(reports["state"]["speed"], want[:, 3])
        assert [r.state for r in sc.agents()] == [citra.AgentState(*s) for s in want]
        sc.set_agent_state(int(ids[0]), (1.0, 2.0, 0.5, 0.0))
        assert sc.agent(int(ids[0])).state == (1.0, 2.0, 0.5, 0.0)


def test_reports_are_written_into_the_callers_array(junction):
    with citra.Scene(junction) as sc:
        for k in range(3):
            sc.add_agent((10.0 * (k + 1), 58.4, 0.0, 0.0), mode=HOST)
        buf = np.zeros(5, dtype=citra.REPORT_DTYPE)
        rows = sc.agent_reports(out=buf)
        assert len(rows) == 3 and np.shares_memory(rows, buf) and buf["id"].tolist() == [1, 2, 3, 0, 0]
        with pytest.raises(CitraError) as e:
            sc.agent_reports(out=np.zeros(2, dtype=citra.REPORT_DTYPE))
        assert e.value.status == Status.BUFFER_TOO_SMALL


def test_a_failed_batch_changes_nothing(junction):
    with citra.Scene(junction) as sc:
        a = sc.add_agent(EAST, mode=HOST)
        with pytest.raises(CitraError) as e:
            sc.set_agent_states([a, 999], [[1.0, 1.0, 0.0, 1.0], [2.0, 2.0, 0.0, 1.0]])
        assert e.value.status == Status.NOT_FOUND and e.value.message
        with pytest.raises(CitraError) as e:
            sc.set_agent_states([a], [[1.0, 1.0, 0.0, -1.0]])          # agents do not reverse
        assert e.value.status == Status.INVALID_ARGUMENT
        with pytest.raises(CitraError) as e:
            sc.set_agent_states([a], np.zeros((2, 4)))
        assert e.value.status == Status.INVALID_ARGUMENT and "shape" in e.value.message
        assert sc.agent(a).state == EAST


def test_birdviews_are_rendered_into_caller_arrays(junction):
    with citra.Scene(junction) as sc:
        ids = [sc.add_agent(EAST, mode=HOST), sc.add_agent((30.0, 58.4, 0.0, 0.0), mode=HOST)]
        out = np.full((2,) + sc.birdview_shape, -1.0, dtype=np.float32)
        got = sc.render_birdviews(ids, out=out)
        assert got is out and out.min() >= 0.0 and out.max() <= 1.0
        one = np.empty(sc.birdview_shape, dtype=np.float32)
        assert sc.render_birdview(ids[1], out=one) is one and np.array_equal(one, out[1])
        # the other car, 10 m ahead, is in the first car's "other_agents" plane
        assert out[0, sc.raster.channels.index("other_agents")].sum() > 10
        with pytest.raises(CitraError) as e:
            sc.render_birdviews(ids, out=np.empty((1,) + sc.birdview_shape, np.float32))
        assert e.value.status == Status.BUFFER_TOO_SMALL
        with pytest.raises(CitraError) as e:
            sc.render_birdviews(ids, out=np.empty((3,) + sc.birdview_shape, np.float32))
        assert e.value.status == Status.INVALID_ARGUMENT
        with pytest.raises(CitraError) as e:
            sc.render_birdviews(ids, out=np.empty((2,) + sc.birdview_shape, np.float64))
        assert e.value.status == Status.INVALID_ARGUMENT and "float32" in e.value.message
        with pytest.raises(CitraError) as e:
            sc.render_birdviews([12345])
        assert e.value.status == Status.NOT_FOUND


def test_render_only_scenes_take_a_raster(junction):
    raster = citra.Raster(32, 48, 0.5, 16.0, 40.0, ("drivable_area", "ego"))
    with citra.Scene(junction, raster=raster) as sc:
        a = sc.add_agent(EAST, mode=HOST)
        assert sc.render_birdview(a).shape == (2, 48, 32)
        model_driven = sc.add_agent((30.0, 58.4, 0.0, 0.0))
        with pytest.raises(CitraError) as e:
            sc.step()
        assert e.value.status == Status.NO_MODEL
        sc.remove_agent(model_driven)
        sc.step()
    with pytest.raises(CitraError):
        citra.Scene(junction, raster=citra.Raster(64, 64, 0.6, 32.0, 44.0, ("no_such_channel",)))


def test_topdown_pictures_fill_caller_arrays_at_any_row_stride(scene, tmp_path):
    scene.add_agent(EAST)
    small = scene.render_topdown((30.0, 58.4), meters_per_pixel=0.5, width=40, height=30)
    assert small.shape == (30, 40, 4) and small.dtype == np.uint8 and (small[..., 3] == 255).all()
    canvas = np.zeros((50, 100, 4), dtype=np.uint8)
    inset = scene.render_topdown((30.0, 58.4), meters_per_pixel=0.5, width=40, height=30, out=canvas[10:40, 20:60])
    assert np.shares_memory(inset, canvas) and np.array_equal(canvas[10:40, 20:60], small)
    assert not canvas[:10].any() and not canvas[:, :20].any()          # nothing outside the inset
    with pytest.raises(CitraError):
        scene.render_topdown((0.0, 0.0), width=40, height=30, out=np.zeros((30, 40, 3), np.uint8))
    scene.write_png(tmp_path / "s.png", (30.0, 58.4), width=64, height=32)
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_recurrent_state_round_trips_and_render_only_scenes_have_none(scene, junction):
    a = scene.add_agent(EAST)
    scene.step()
    h = scene.get_recurrent_state(a)
    assert h.shape == (scene.model.info.recurrent_size,) and h.dtype == np.float32 and h.any()
    scene.set_recurrent_state(a, np.zeros_like(h))
    out = np.ones_like(h)
    assert scene.get_recurrent_state(a, out=out) is out and not out.any()
    with pytest.raises(CitraError) as e:
        scene.set_recurrent_state(a, np.zeros(3, np.float32))
    assert e.value.status == Status.INVALID_ARGUMENT
    with citra.Scene(junction) as sc:
        with pytest.raises(CitraError) as e:
            sc.get_recurrent_state(sc.add_agent(EAST, mode=HOST))
        assert e.value.status == Status.NO_MODEL


def test_lights(junction):
    with citra.Scene(junction) as sc:
        sc.set_light_states([LightState.RED] * len(junction.light_ids))
        sc.set_light_state(junction.light_ids[0], LightState.GREEN)
        sc.run_light_programs()
        sc.run_light_programs(False)
        with pytest.raises(CitraError) as e:
            sc.set_light_state("no such light", LightState.RED)
        assert e.value.status == Status.NOT_FOUND
        with pytest.raises(CitraError) as e:
            sc.set_light_states([LightState.RED])
        assert e.value.status == Status.INVALID_ARGUMENT


def test_a_red_light_run_is_reported(junction):
    # drive a host car over the eastbound stop line (the lane ends at x = 52.8) under red
    with citra.Scene(junction) as sc:
        sc.set_light_states([LightState.RED] * len(junction.light_ids))
        a = sc.add_agent((48.0, 58.4, 0.0, 8.0), mode=HOST)
        for k in range(1, 8):
            sc.set_agent_state(a, (48.0 + 0.8 * k, 58.4, 0.0, 8.0))
            sc.step()
        assert sc.agent(a).red_light_violations == 1


def test_the_seed_repeats_a_run_and_another_seed_differs(junction, fixture_model):
    def run(seed):
        with citra.Scene(junction, fixture_model, seed=seed) as sc:
            a = sc.add_agent(EAST)
            for _ in range(10):
                sc.step()
            return sc.agent(a).state
    assert run(5) == run(5) and run(5) != run(6)
    with pytest.raises(CitraError):
        citra.Scene(junction, fixture_model, seed=-1)


def test_a_closed_scene_refuses_calls(junction):
    sc = citra.Scene(junction)
    a = sc.add_agent(EAST, mode=HOST)
    sc.close()
    for call in (sc.step, lambda: sc.agent(a), lambda: sc.render_birdview(a)):
        with pytest.raises(CitraError) as e:
            call()
        assert e.value.status == Status.INVALID_HANDLE and "closed" in e.value.message
    sc.close()


def test_a_model_scene_renders_the_models_raster_only(junction, fixture_model):
    with pytest.raises(CitraError) as e:
        citra.Scene(junction, fixture_model, raster=citra.Raster.standard())
    assert e.value.status == Status.INVALID_ARGUMENT


def test_scenes_run_on_several_threads_at_once(junction, fixture_model):
    # ctypes releases the GIL during library calls; each thread owns its scene
    from concurrent.futures import ThreadPoolExecutor

    def run(seed):
        with citra.Scene(junction, fixture_model, seed=seed) as sc:
            a = sc.add_agent(EAST)
            for _ in range(20):
                sc.step()
            return sc.agent(a).state
    serial = [run(s) for s in range(4)]
    with ThreadPoolExecutor(4) as pool:
        assert list(pool.map(run, range(4))) == serial


def test_the_last_step_profile_has_wall_and_cpu_times(scene):
    assert scene.last_step_profile().step == 0
    scene.add_agent(EAST)
    scene.step()
    scene.step()
    p = scene.last_step_profile()
    assert isinstance(p, citra.StepProfile) and p.step == 2 and p.model_agents == 1
    assert p.total > 0 and 0 < p.total_cpu <= p.total + 2e-3
    assert p.total == pytest.approx(p.render + p.model + p.kinematics_and_checks)


def test_latent_scale_round_trips_and_refuses_out_of_range_values(scene):
    assert scene.latent_scale == 1.0
    scene.latent_scale = 0.0
    assert scene.latent_scale == 0.0
    for bad in (-0.5, 4.5, math.nan):
        with pytest.raises(CitraError) as e:
            scene.latent_scale = bad
        assert e.value.status == Status.INVALID_ARGUMENT
        assert scene.latent_scale == 0.0
