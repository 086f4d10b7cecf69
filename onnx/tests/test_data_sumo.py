"""End-to-end tests that need SUMO (skipped when eclipse-sumo is missing)."""
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
pytest.importorskip("sumo", reason="eclipse-sumo not installed")
pytest.importorskip("pyarrow")

from citra_data.conventions import wrap_angle
from citra_data.loader import iter_segments, load_manifest
from citra_data.pipeline import generate

LOCS = ["gen_grid_4x4_1lane_tls", "sumo_cross", "carla_Town01"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    root = tmp_path_factory.mktemp("quick")
    m = generate(root, quick=True, procs=2, only=LOCS, log=lambda s: None)
    return root, m


def test_quick_manifest(quick):
    root, m = quick
    assert all(m["locations"][n]["ok"] for n in LOCS)
    assert m["totals"]["train"] > 50 and m["totals"]["val"] > 5 and m["totals"]["ood"] > 5
    assert set(m["segments"]["ood"]) == {"carla_Town01"}
    assert "carla_Town01" not in m["segments"]["train"]
    for n in LOCS:
        assert (root / "maps" / f"{n}.net.xml").exists()
    assert m["locations"]["gen_grid_4x4_1lane_tls"]["lights"] > 0
    assert load_manifest(root)["totals"] == m["totals"]


def test_quick_segments(quick):
    root, m = quick
    n = 0
    errs = []
    saw_green = saw_red = False
    for s in iter_segments("train", root):
        n += 1
        assert s.states.shape[1] == 40 and s.mask[0].all()
        assert (root / s.map_path).exists()
        assert s.light_states.shape == (40, len(s.light_ids))
        if s.light_states.size:
            saw_green |= bool((s.light_states == 3).any())
            saw_red |= bool((s.light_states == 1).any())
        assert set(np.unique(s.agent_class)) <= {0, 1, 2, 3, 4}
        assert np.all((s.length > 1.5) & (s.length < 19)) and np.all(s.lr > 0)
        # heading (from the SUMO angle) agrees with the direction of motion of the box centre
        st = s.states[0]
        d = st[1:, :2] - st[:-1, :2]
        mv = np.hypot(*d.T) > 0.3
        errs.append(np.abs(wrap_angle(np.arctan2(d[mv, 1], d[mv, 0]) - st[:-1][mv, 2])))
        # the whole ego track contains the segment
        assert np.isin(s.frames, s.ego_track_frames).all()
    assert n == m["totals"]["train"]
    assert saw_green and saw_red
    e = np.concatenate(errs)
    assert np.median(e) < 0.02 and np.mean(e < 0.2) > 0.97
    for s in iter_segments("val", root):
        assert s.states.shape[1] == 80


def test_deterministic(quick, tmp_path):
    root, m = quick
    m2 = generate(tmp_path, quick=True, procs=1, only=["sumo_cross"], log=lambda s: None)
    a = sorted((root / "train" / "sumo_cross").glob("*.npz"))
    b = sorted((tmp_path / "train" / "sumo_cross").glob("*.npz"))
    assert a and [p.name for p in a] == [p.name for p in b]
    for p, q in zip(a, b):
        assert hashlib.sha256(p.read_bytes()).digest() == hashlib.sha256(q.read_bytes()).digest()
    assert hashlib.sha256((root / "maps/sumo_cross.net.xml").read_bytes()).digest() == \
        hashlib.sha256((tmp_path / "maps/sumo_cross.net.xml").read_bytes()).digest()
