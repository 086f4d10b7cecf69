"""Real-data loaders on the fixture files in tests/fixtures (written in the
documented INTERACTION and levelXData schemas by fixtures/make_fixtures.py)."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
pytest.importorskip("pandas")

from citra_data.loader import iter_segments, load_manifest
from citra_data.real import (find_interaction_files, find_levelx_recordings, load_interaction_csv,
                             load_levelx_recording, make_real_dataset)

FIX = Path(__file__).parent / "fixtures"


def _track(run, aid):
    a = list(run.agent_ids).index(aid)
    s, e = run.track_offsets[a], run.track_offsets[a + 1]
    return a, run.track_frame[s:e], run.track_xy[s:e], run.track_heading[s:e], run.track_speed[s:e]


def test_interaction_loader():
    files = find_interaction_files(FIX / "interaction")
    assert [f.name for f in files] == ["vehicle_tracks_000.csv"]
    run = load_interaction_csv(files[0])
    assert run.agent_ids.tolist() == ["1", "2", "3"]
    assert run.agent_class.tolist() == [0, 2, 0]
    assert run.num_frames == 60
    a, fr, xy, h, v = _track(run, "1")
    np.testing.assert_array_equal(fr, np.arange(60))
    np.testing.assert_allclose(xy[:, 0], 1.0 * np.arange(60), atol=2e-3)
    np.testing.assert_allclose(v, 10.0, atol=1e-3)
    a, fr, xy, h, v = _track(run, "3")
    assert len(fr) == 50 and run.agent_length[a] == pytest.approx(4.2)
    np.testing.assert_allclose(h, math.pi / 2, atol=1e-4)
    assert run.agent_lr[a] == pytest.approx(0.39 * 4.2, rel=1e-5)
    assert not run.track_flag.any()
    assert len(run.light_ids) == 0 and run.light_states.shape == (60, 0)


def test_ind_loader_resamples_to_10hz():
    recs = find_levelx_recordings(FIX / "ind")
    assert len(recs) == 1
    run = load_levelx_recording(*recs[0])
    assert run.agent_ids.tolist() == ["0", "1", "2"]          # pedestrian (3) skipped
    assert run.agent_class.tolist() == [0, 2, 0]
    # 150 frames at 25 Hz = 0 .. 5.96 s -> 10 Hz frames 0..59
    a, fr, xy, h, v = _track(run, "0")
    np.testing.assert_array_equal(fr, np.arange(60))
    np.testing.assert_allclose(xy[:, 0], np.arange(60) * 1.0, atol=1e-3)
    # truck on a circle: heading is tangent, +pi/2 ahead of the polar angle, and speed 5
    a, fr, xy, h, v = _track(run, "1")
    t = fr * 0.1
    ang = -math.pi / 2 + 0.25 * t
    np.testing.assert_allclose(xy[:, 0], 20 * np.cos(ang), atol=0.02)
    np.testing.assert_allclose(xy[:, 1], 50 + 20 * np.sin(ang), atol=0.02)
    np.testing.assert_allclose(np.cos(h - (ang + math.pi / 2)), 1.0, atol=1e-5)
    np.testing.assert_allclose(v, 5.0, atol=1e-3)
    assert not run.track_flag.any()


def test_highd_loader_converts_corner_and_flips_y():
    recs = find_levelx_recordings(FIX / "highd")
    run = load_levelx_recording(*recs[0])
    assert run.agent_class.tolist() == [0, 2]
    a, fr, xy, h, v = _track(run, "1")
    # 100 frames at 25 Hz -> 0..3.96 s -> frames 0..39
    np.testing.assert_array_equal(fr, np.arange(40))
    # frame f (from 1) is at t = f / 25 s; 10 Hz frame k at k * 0.1 s, numbered from the first (k = 1)
    np.testing.assert_allclose(xy[:, 0], 10 + 2.3 + 30 * ((fr + 1) * 0.1 - 0.04), atol=1e-6)
    np.testing.assert_allclose(xy[:, 1], -20.0, atol=1e-6)     # (20 - 0.9) + 1.8/2, y flipped
    np.testing.assert_allclose(h, 0.0, atol=1e-9)
    a, fr, xy, h, v = _track(run, "2")
    np.testing.assert_allclose(np.abs(h), math.pi, atol=1e-9)   # driving west
    np.testing.assert_allclose(xy[:, 1], -8.0, atol=1e-6)
    assert run.agent_length[a] == pytest.approx(12.0) and run.agent_width[a] == pytest.approx(2.5)


@pytest.mark.parametrize("fmt,sub,mapf", [("interaction", "interaction", "interaction/maps/TestScene.osm"),
                                          ("levelx", "ind", None)])
def test_make_real_dataset(tmp_path, fmt, sub, mapf):
    s = make_real_dataset(fmt, FIX / sub, tmp_path, "TestScene", map_file=(FIX / mapf) if mapf else None,
                          val_every=0, seg_len=40, stride=10, egos=2)
    assert s["segments"]["train"] > 0
    segs = list(iter_segments("train", tmp_path))
    assert len(segs) == s["segments"]["train"]
    for seg in segs:
        assert seg.states.shape[1] == 40 and seg.mask[0].all()
        assert seg.location == "TestScene"
        if mapf:
            assert seg.map_path == "maps/TestScene.osm" and (tmp_path / seg.map_path).exists()
    assert load_manifest(tmp_path)["format"] == fmt
