import hashlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_data.loader import Shard, iter_segments, list_shards
from citra_data.shards import write_shard
from citra_data.tracks import (FLAG_COLLISION, FLAG_GAP, FLAG_JUMP, boxes_overlap, build_run,
                               cut_segments, flag_collisions, flag_jumps)


def lane_run(n_agents=6, frames=200, gap_m=15.0, v=10.0, lanes=1, jump=None, teleport=None):
    """Agents driving east at v m/s, `gap_m` apart, entering one after another."""
    keys, fr, xs, ys, hs, vs = [], [], [], [], [], []
    info = {}
    for a in range(n_agents):
        f = np.arange(frames)
        x = -a * gap_m + v * 0.1 * f
        y = np.full(frames, 3.2 * (a % lanes))
        if jump is not None and jump[0] == a:
            y[f >= jump[1]] += 3.2          # instantaneous lane change
        if teleport is not None and teleport[0] == a:
            keep = (f < teleport[1]) | (f >= teleport[1] + 30)
            f, x, y = f[keep], x[keep], y[keep]
            x[f >= teleport[1]] += 200.0
        keys.append(np.full(len(f), f"v{a}")); fr.append(f); xs.append(x); ys.append(y)
        hs.append(np.zeros(len(f))); vs.append(np.full(len(f), v))
        info[f"v{a}"] = (0, 4.5, 1.8, 0.39 * 4.5)
    run = build_run(np.concatenate(keys), np.concatenate(fr), np.concatenate(xs), np.concatenate(ys),
                    np.concatenate(hs), np.concatenate(vs), info, num_frames=frames)
    flag_jumps(run)
    return run


def test_build_run_sorted_and_dedup():
    run = build_run(["b", "a", "a", "a"], [0, 1, 0, 1], [0, 1, 0, 2], [0, 0, 0, 0], [0] * 4, [1] * 4,
                    {"a": (0, 4, 2, 1.5), "b": (2, 9, 2.5, 3)})
    assert run.agent_ids.tolist() == ["a", "b"]
    assert run.track_offsets.tolist() == [0, 2, 3]
    assert run.track_frame.tolist() == [0, 1, 0]
    assert run.track_xy[1, 0] == 1.0   # first of the duplicated (a, 1) rows kept
    assert run.agent_class.tolist() == [0, 2]


def test_cut_segments_basic():
    run = lane_run()
    seg, drops = cut_segments(run, seg_len=40, stride=20, egos_per_window=2, radius=50.0,
                              rng=np.random.default_rng(1))
    assert drops["jump"] == drops["collision"] == drops["overlap"] == 0
    n_windows = len(range(0, 200 - 40 + 1, 20))
    assert len(seg) == n_windows * 2 == drops["candidates"]
    assert np.all(seg.length == 40)
    for i in range(len(seg)):
        mem = seg.agents[seg.agent_offsets[i]:seg.agent_offsets[i + 1]]
        assert mem[0] == seg.ego[i]
        # 15 m spacing, 50 m radius: the 3 nearest on each side
        ego = seg.ego[i]
        expect = {a for a in range(6) if abs(a - ego) * 15.0 <= 50.0}
        assert set(mem.tolist()) == expect


def test_cut_segments_max_agents_and_radius():
    run = lane_run(n_agents=10, gap_m=5.0, lanes=2)
    seg, _ = cut_segments(run, 40, 40, 1, radius=12.0, max_agents=3, rng=np.random.default_rng(0))
    for i in range(len(seg)):
        mem = seg.agents[seg.agent_offsets[i]:seg.agent_offsets[i + 1]]
        assert len(mem) <= 3


def test_jump_flag_and_drop():
    run = lane_run(jump=(2, 100))
    rows = np.nonzero(run.track_flag & FLAG_JUMP)[0]
    assert len(rows) == 1 and run.track_frame[rows[0]] == 100
    seg, drops = cut_segments(run, 40, 20, 6, radius=1e3, rng=np.random.default_rng(0))
    assert drops["jump"] > 0
    assert drops["jump"] + len(seg) == drops["candidates"]
    for i in range(len(seg)):   # no kept segment contains frame 100 of agent 2 (everyone is within radius)
        assert not (seg.start[i] <= 100 < seg.start[i] + 40)


def test_teleport_gap_flag_and_drop():
    run = lane_run(teleport=(1, 80))
    assert np.any(run.track_flag & FLAG_GAP)
    seg, drops = cut_segments(run, 40, 10, 6, radius=1e3, rng=np.random.default_rng(0))
    assert drops["jump"] > 0
    for i in range(len(seg)):
        mem = seg.agents[seg.agent_offsets[i]:seg.agent_offsets[i + 1]]
        if 1 in mem:
            assert seg.start[i] + 40 <= 110 or seg.start[i] > 110


def test_smooth_lane_change_not_flagged():
    # a 3.2 m lane change over 3 s is continuous
    f = np.arange(100)
    y = np.clip((f - 30) / 30.0, 0, 1) * 3.2
    run = build_run(["a"] * 100, f, f * 1.0, y, np.zeros(100), np.full(100, 10.0), {"a": (0, 4.5, 1.8, 1.7)})
    flag_jumps(run)
    assert not run.track_flag.any()


def test_collision_flag_and_drop():
    run = lane_run()
    flag_collisions(run, [(120, "v0", "v1"), (5, "nobody", "v9")])
    f = run.track_frame[run.track_flag & FLAG_COLLISION > 0]
    assert f.min() == 110 and f.max() == 150
    seg, drops = cut_segments(run, 40, 20, 6, radius=1e3, rng=np.random.default_rng(0))
    assert drops["collision"] > 0
    assert drops["collision"] + len(seg) == drops["candidates"]


def test_overlap_drop():
    # two agents on top of each other (same lane, 2 m apart, 4.5 m long)
    f = np.arange(60)
    run = build_run(["a"] * 60 + ["b"] * 60, np.concatenate([f, f]), np.concatenate([f * 1.0, f * 1.0 + 2.0]),
                    np.zeros(120), np.zeros(120), np.full(120, 10.0),
                    {"a": (0, 4.5, 1.8, 1.7), "b": (0, 4.5, 1.8, 1.7)})
    seg, drops = cut_segments(run, 40, 20, 2, rng=np.random.default_rng(0))
    assert len(seg) == 0 and drops["overlap"] == drops["candidates"] > 0


def test_boxes_overlap():
    c = np.array([[0.0, 0.0]])
    assert boxes_overlap(c, [0.0], 4, 2, np.array([[3.9, 0.0]]), [0.0], 4, 2)[0]
    assert not boxes_overlap(c, [0.0], 4, 2, np.array([[4.1, 0.0]]), [0.0], 4, 2)[0]
    assert not boxes_overlap(c, [0.0], 4, 2, np.array([[0.0, 2.1]]), [0.0], 4, 2)[0]
    # rotated 90 degrees: extends 2 m in y
    assert boxes_overlap(c, [0.0], 4, 2, np.array([[0.0, 2.9]]), [math.pi / 2], 4, 2)[0]
    assert not boxes_overlap(c, [math.pi / 4], 4, 0.2, np.array([[1.5, -1.5]]), [math.pi / 4], 4, 0.2)[0]


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def test_shard_roundtrip_and_determinism(tmp_path):
    run = lane_run(n_agents=8)
    run.light_ids = np.array(["T:0", "T:1"])
    run.light_states = np.zeros((200, 2), np.int8)
    run.light_states[100:, 1] = 3
    run.light_pos = np.zeros((2, 3), np.float32)
    seg, _ = cut_segments(run, 40, 20, 2, radius=30.0, rng=np.random.default_rng(0))
    meta = {"location": "loc", "split": "train", "map": "maps/loc.net.xml"}
    p1 = tmp_path / "train" / "loc" / "run00.npz"
    p1.parent.mkdir(parents=True)
    write_shard(p1, run, seg, meta)
    p2 = tmp_path / "copy.npz"
    write_shard(p2, run, seg, meta)
    assert _sha(p1) == _sha(p2)
    assert list_shards("train", tmp_path) == [p1]
    segs = list(iter_segments("train", tmp_path))
    assert len(segs) == len(seg)
    for i, s in enumerate(segs):
        T = 40
        assert s.states.shape == (len(s.agent_ids), T, 4) and s.mask.shape == (len(s.agent_ids), T)
        assert s.mask[0].all() and s.ego_index == 0
        assert s.map_path == "maps/loc.net.xml" and s.location == "loc"
        assert s.light_states.shape == (T, 2)
        assert (s.light_states[:, 1] == (3 if s.frames[0] >= 100 else 0)).all() or s.frames[0] < 100 < s.frames[-1]
        # states agree with the run
        a = list(run.agent_ids).index(s.agent_ids[0])
        lo = run.track_offsets[a]
        fr = run.track_frame[lo:run.track_offsets[a + 1]]
        k = lo + np.searchsorted(fr, s.frames)
        np.testing.assert_allclose(s.states[0, :, :2], run.track_xy[k])
        # whole ego track
        assert len(s.ego_track_frames) == len(fr)
        np.testing.assert_array_equal(s.ego_track_frames, fr)
        assert s.ego_track_states.shape == (len(fr), 4) and s.ego_track_flags.shape == (len(fr),)
        assert s.agent_class.dtype == np.int8
        np.testing.assert_allclose(s.lr, 0.39 * 4.5, rtol=1e-5)
    sh = Shard(p1, tmp_path)
    assert sh.meta["num_segments"] == len(seg) and sh.meta["format"] == "citra-shard-1"
    # shuffled iteration yields the same set
    assert len(list(iter_segments("train", tmp_path, shuffle_seed=3))) == len(seg)
