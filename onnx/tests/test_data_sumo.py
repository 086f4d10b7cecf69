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


def _longest_standstill(run, a):
    """Frames of agent a's longest stretch below 0.1 m/s."""
    sp = run.track_speed[run.track_offsets[a]:run.track_offsets[a + 1]]
    edges = np.nonzero(np.diff(np.concatenate([[0], (sp < 0.1).astype(int), [0]])))[0]
    return int((edges[1::2] - edges[::2]).max()) if len(edges) else 0


def test_stopped_cars_halt_in_their_lane_and_are_never_egos(quick, tmp_path):
    """`RunConfig.stop_share`: the chosen trips halt once in a lane (most stand
    still for 8 s or more), no segment takes them as its ego,
    and a run without stops is the run v1 always made (same trips, no halts)."""
    from citra_data.traffic import RunConfig, run_sumo
    from citra_data.tracks import cut_segments
    root, _ = quick
    net = root / "maps" / "sumo_cross.net.xml"
    cfg = RunConfig("sumo_cross", net, 5, 60.0, 120.0, [0.3], "max", 20.0, stop_share=0.3)
    run, info = run_sumo(cfg, tmp_path / "stops")
    halting = np.nonzero(run.never_ego)[0]
    assert info["stopping_vehicles"] == len(halting) > 3
    longest = [_longest_standstill(run, a) for a in halting]
    assert max(longest) >= 80 and np.mean(np.array(longest) >= 80) > 0.5, longest
    seg, _ = cut_segments(run, 40, 20, 3, rng=np.random.default_rng(0))
    assert len(seg) > 0 and not np.isin(seg.ego, halting).any()
    # the halting cars are there as other agents
    assert np.isin(seg.agents, halting).any()
    plain, _ = run_sumo(RunConfig("sumo_cross", net, 5, 60.0, 120.0, [0.3], "max", 20.0), tmp_path / "plain")
    assert not plain.never_ego.any()
    # the same cars without their halts stand far less
    ids = set(run.agent_ids[halting])
    plain_longest = [_longest_standstill(plain, a) for a in range(plain.num_agents) if plain.agent_ids[a] in ids]
    assert np.mean(plain_longest) < 0.5 * np.mean(longest), (plain_longest, longest)


def test_stops_supplement_uses_the_builds_maps_and_its_training_locations(quick, tmp_path):
    from citra_data.loader import manifest_content_hash
    root, _ = quick
    sup = tmp_path / "sup"
    m = generate(sup, quick=True, procs=2, only=LOCS, log=lambda s: None, stops=0.3, maps_from=root)
    assert m["supplement"] == {"stop_share": 0.3, "maps_from": root.name, "maps_from_hash": manifest_content_hash(root)}
    assert set(m["segments"]) == {"train", "val"}
    assert set(m["segments"]["train"]) == {"gen_grid_4x4_1lane_tls", "sumo_cross"}   # no held-out town
    for n in m["segments"]["train"]:
        assert (sup / "maps" / f"{n}.net.xml").read_bytes() == (root / "maps" / f"{n}.net.xml").read_bytes()
    assert sum(r["stopping_vehicles"] for r in m["runs"]) > 0
    with pytest.raises(ValueError):
        generate(tmp_path / "bad", quick=True, only=LOCS, stops=0.3, log=lambda s: None)


def test_more_runs_supplement_continues_the_builds_runs_with_new_seeds(quick, tmp_path):
    """make_dataset.py --more-runs: train runs after the build's own (new seeds,
    its maps, its plan but the frames asked for), which combine_datasets.py joins."""
    import json
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from combine_datasets import combine
    root, _ = quick
    more = tmp_path / "more"
    m = generate(more, quick=True, procs=2, only=LOCS, log=lambda s: None, more_runs=2, maps_from=root,
                 train_frames=60)
    base = json.loads((root / "manifest.json").read_text())
    first = base["plans"]["train"]["runs"]
    assert m["supplement"]["more_runs"] == 2 and m["supplement"]["first_run"] == first
    assert set(m["segments"]) == {"train"} and set(m["segments"]["train"]) == {"gen_grid_4x4_1lane_tls", "sumo_cross"}
    assert m["plans"]["train"]["seg_len"] == 60
    assert sorted({r["run"] for r in m["runs"]}) == [first, first + 1]
    seeds = {(r["location"], r["seed"]) for r in base["runs"] if r["split"] == "train"}
    assert not seeds & {(r["location"], r["seed"]) for r in m["runs"]}
    c = combine(root, more, tmp_path / "combined")
    for n in m["segments"]["train"]:
        assert c["segments"]["train"][n] == base["segments"]["train"][n] + m["segments"]["train"][n]
    with pytest.raises(ValueError):
        generate(tmp_path / "bad", quick=True, only=LOCS, more_runs=2, log=lambda s: None)
