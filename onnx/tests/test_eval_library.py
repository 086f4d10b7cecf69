"""The evaluation harness through libcitra (skips without the library; the
dataset parts skip without the dataset)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval import capi  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIXTURE_MODEL = ROOT / "onnx/models/fixture.onnx"
TINY = ROOT / "tests/fixtures/maps/tiny.net.xml"
from citra_data.loader import DEFAULT_ROOT as DATA  # noqa: E402  ($CITRA_DATA; make test: the quick dataset)

pytestmark = pytest.mark.skipif(not capi.library_available() or not FIXTURE_MODEL.exists(),
                                reason="libcitra.so (make lib) or the fixture model is absent")


@pytest.fixture(scope="module")
def lib():
    try:
        return capi.Citra()
    except (capi.CitraError, OSError) as e:
        pytest.skip(f"cannot load libcitra: {e}")


def test_scene_roundtrip_on_tiny_map(lib):
    model = lib.load_model(FIXTURE_MODEL)
    m = lib.load_map(TINY)
    sc = capi.Scene(model, m, seed=3)
    ego = sc.add_agent((4.5, 1.9, 1.75), (58.4, 40.0, -np.pi / 2, 5.0), capi.MODE_MODEL)
    host = sc.add_agent((4.5, 1.9, 1.75), (capi.PARK_X, capi.PARK_Y, 0.0, 0.0), capi.MODE_HOST)
    sc.set_target_speed(ego, 6.0)
    for _ in range(10):
        sc.set_states(np.array([host], dtype=np.uint64), np.array([[capi.PARK_X, capi.PARK_Y, 0.0, 0.0]]))
        sc.step()
    r = sc.report(ego)
    assert r.has_target_speed and abs(r.target_speed - 6.0) < 1e-9
    assert r.state.y < 40.0            # drove south
    assert not r.collision             # the parked agent is far away


def test_same_seed_same_rollout_different_seed_differs(lib):
    model = lib.load_model(FIXTURE_MODEL)
    m = lib.load_map(TINY)

    def run(seed):
        sc = capi.Scene(model, m, seed=seed)
        e = sc.add_agent((4.5, 1.9, 1.75), (58.4, 40.0, -np.pi / 2, 5.0), capi.MODE_MODEL)
        xs = []
        for _ in range(5):
            sc.step()
            s = sc.report(e).state
            xs.append((s.x, s.y, s.heading, s.speed))
        return np.array(xs)

    assert np.array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))     # the latent noise depends on the seed


@pytest.mark.skipif(not (DATA / "manifest.json").exists(), reason="dataset not built")
def test_indist_job_on_two_segments():
    from citra_eval import indist
    refs = indist.select_segments(DATA, 2, seed=0)
    assert refs == indist.select_segments(DATA, 2, seed=0)
    job = {"model_path": str(FIXTURE_MODEL), "model_name": "fixture", "cond": "W/TS", "T": 40, "horizons": [40],
           "refs": refs, "samples": 2, "root": str(DATA)}
    r = indist.run_job(job)
    agg = indist.aggregate(r["per_seg"][40])
    assert agg["segments"] == 2
    assert 0.0 <= agg["miss_rate"] <= 1.0 and agg["ADE"] >= 0.0
    replay = indist.run_job({**job, "model_name": "data", "cond": "-", "samples": 1})
    assert indist.aggregate(replay["per_seg"][40])["ADE"] == 0.0


@pytest.mark.skipif(not (DATA / "manifest.json").exists(), reason="dataset not built")
def test_moving_egos_are_the_first_movers_of_the_selection(lib):
    """The diagnosis scripts' sample: in the selection's order, every ego that
    moves is taken and every one passed over stands (nearly) still."""
    from citra_eval import indist
    maps = indist.MapCache(lib, DATA)
    got = list(indist.moving_egos(DATA, 6, maps, 40))
    order = indist.select_segments(DATA, 18, seed=20240611)
    refs = [r for r, _, _ in got]
    assert 0 < len(got) <= 6 and refs == [r for r in order if r in refs]
    path = lambda gt: np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1).sum()  # noqa: E731
    assert all(path(prep.gt) > indist.MOVING_PATH_M for _, _, prep in got)
    segments = indist.SegmentCache(DATA)
    for ref in order[:order.index(refs[-1])]:
        if ref not in refs:
            seg = segments.get(ref)
            assert path(indist.prepare(seg, maps.get(seg.map_path), 40).gt) <= indist.MOVING_PATH_M, ref


@pytest.mark.skipif(not (DATA / "maps/carla_Town01.net.xml").exists(), reason="dataset maps not built")
def test_ood_start_on_road_town01(lib):
    from citra_eval import ood
    net = DATA / "maps/carla_Town01.net.xml"
    m = lib.load_map(net)
    lanes = ood.LaneIndex(net)
    cases = {"locations": ["Town01"], "waypoint_suite": [[[196.55258836675765, 55.15273370007263],
                                                           [169.7120541793087, 54.689965869254536],
                                                           [157.68009057803843, 40.344163113893856]]],
             "scenarios": [None], "car_sequence_suite": [{}], "background_traffic": {}}
    for i in range(5):
        init = ood.make_init(cases, 0, i, False, lanes)
        assert not ood.start_check(lib, m, init)["off_road"]
    ep = ood.run_episode(lib.load_model(FIXTURE_MODEL), m, init, 1, "W")
    assert 1 <= ep["steps"] <= ood.EPISODE_STEPS
