"""Algorithms 2 and 3, last-timestep conditions, reach rules and switches."""
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train.conditions import (ConditionConfig, ConditionTracker, EgoConditions, clean_future_track,  # noqa: E402
                                    draw_switches, last_timestep_conditions, make_conditions,
                                    sample_target_speeds, sample_waypoints, slowing_explained, ahead_in_lane)


def straight_track(K=200, v=10.0):
    t = np.arange(K)
    xy = np.stack([t * v * 0.1, np.zeros(K)], 1)
    return np.concatenate([xy, np.zeros((K, 1)), np.full((K, 1), v)], 1)


def fake_segment(K=200, T=40, start=20, flag_at=None):
    tr = straight_track(K)
    flags = np.zeros(K, dtype=np.uint8)
    if flag_at is not None:
        flags[flag_at] = 1
    frames = np.arange(K, dtype=np.int32) + 100
    states = tr[None, start:start + T].copy()
    return SimpleNamespace(ego_track_states=tr, ego_track_frames=frames, ego_track_flags=flags,
                           frames=frames[start:start + T], states=states, ego_index=0)


def test_waypoints_spacing_in_range_and_ordered():
    tr = straight_track(400)
    rng = np.random.default_rng(0)
    wps = sample_waypoints(tr[:, :2], rng, 5.0, 30.0, 10)
    assert 1 <= len(wps) <= 10
    prev = tr[0, :2]
    for w in wps[:-1]:
        d = np.linalg.norm(w - prev)
        assert 5.0 - 1.0 <= d <= 30.0 + 1e-9     # within d_r (samples are 1 m apart)
        assert w[0] > prev[0]                     # in travel order
        prev = w


def test_waypoints_stop_at_track_end_or_n():
    tr = straight_track(50)                      # 49 m long
    wps = sample_waypoints(tr[:, :2], np.random.default_rng(1), 5.0, 10.0, 100)
    assert np.allclose(wps[-1], tr[-1, :2])      # ends at the last sample
    wps = sample_waypoints(straight_track(1000)[:, :2], np.random.default_rng(1), 5.0, 10.0, 3)
    assert len(wps) == 3


def test_waypoints_standing_still_progresses():
    tr = np.zeros((30, 4))
    wps = sample_waypoints(tr[:, :2], np.random.default_rng(0), 5.0, 10.0, 5)
    assert len(wps) == 1 and np.allclose(wps[0], 0.0)


def test_target_speeds_sampled_in_time():
    v = np.arange(300, dtype=float)              # speed = index: reveals t_c
    rng = np.random.default_rng(3)
    ts = sample_target_speeds(v, rng, 10, 40, 10)
    steps = np.diff(np.r_[0, ts])
    assert len(ts) == 10
    assert ((steps >= 10) & (steps <= 40)).all()
    ts = sample_target_speeds(np.arange(25, dtype=float), rng, 10, 40, 10)
    assert ts[-1] == 24 and ((np.diff(np.r_[0, ts]) >= 1).all())


def test_last_timestep_conditions():
    seg = fake_segment()
    c = last_timestep_conditions(seg)
    assert np.allclose(c.waypoints[0], seg.states[0, -1, :2]) and c.speeds[0] == seg.states[0, -1, 3]
    assert last_timestep_conditions(seg, True, False).kind == "W"
    assert last_timestep_conditions(seg, False, True).kind == "TS"


def test_clean_track_starts_at_segment_and_stops_at_flag():
    seg = fake_segment(start=20, flag_at=120)
    tr = clean_future_track(seg)
    assert np.allclose(tr[0], seg.states[0, 0])
    assert len(tr) == 100


def test_switches_give_all_four_kinds():
    rng = np.random.default_rng(0)
    cfg = ConditionConfig(strategy="sampled", p_c=0.75)
    kinds = {"-": 0, "W": 0, "TS": 0, "W/TS": 0}
    seg = fake_segment()
    for _ in range(4000):
        kinds[make_conditions(seg, cfg, rng).kind] += 1
    for k, n in kinds.items():
        assert 0.2 < n / 4000 < 0.3, kinds
    assert make_conditions(seg, ConditionConfig(strategy="none"), rng).kind == "-"
    assert all(draw_switches(ConditionConfig(strategy="none"), rng) == (False, False) for _ in range(50))


def test_tracker_reach_rules():
    c = EgoConditions(np.array([[10.0, 0.0], [30.0, 0.0]]), np.array([5.0, 12.0]))
    tr = ConditionTracker([c])
    assert np.allclose(tr.waypoint(0), [10, 0])
    ts, m = tr.target_speed()
    assert ts[0] == 5.0 and m[0] == 1.0
    assert not tr.update(np.array([[7.9, 0.0, 0.0, 3.9]]))[0]          # 2.1 m away, 1.1 m/s off
    assert tr.kw[0] == 0 and tr.kts[0] == 0
    assert tr.update(np.array([[8.1, 0.0, 0.0, 4.1]]))[0]               # within 2 m and 1 m/s
    assert np.allclose(tr.waypoint(0), [30, 0]) and tr.target_speed()[0][0] == 12.0
    tr.update(np.array([[29.0, 1.0, 0.0, 12.5]]))
    assert tr.waypoint(0) is None
    ts, m = tr.target_speed()
    assert m[0] == 1.0 and ts[0] == 12.0                                # past the list: the last target holds
    assert tr.w_reached[0] == 2 and tr.ts_reached[0] == 2


def test_unknown_strategy():
    with pytest.raises(ValueError):
        make_conditions(fake_segment(), ConditionConfig(strategy="bogus", p_c=1.0), np.random.default_rng(0))


def test_tracker_holds_last_target_speed_and_passes_close_waypoints():
    c = EgoConditions(np.array([[10.0, 0.0], [11.0, 0.0], [30.0, 0.0]]), np.array([5.0]))
    tr = ConditionTracker([c])
    assert tr.update(np.array([[9.5, 0.0, 0.0, 5.5]]))[0]
    assert tr.kw[0] == 2 and np.allclose(tr.waypoint(0), [30, 0])    # both close waypoints passed in one step
    ts, m = tr.target_speed()
    assert ts[0] == 5.0 and m[0] == 1.0                               # the last target speed holds


def test_tracker_follows_the_library_rules():
    """The same host-driven trajectory through libcitra's scene and through
    ConditionTracker: waypoints passed and target-speed flags agree at
    every step (one rule, two implementations, this test keeps them equal)."""
    from citra_eval import capi
    lib = capi.Citra()
    m = lib.load_map(Path(__file__).resolve().parents[2] / "tests/fixtures/maps/tiny.json")
    sc = capi.Scene(None, m)
    wps = np.array([[10.0, 0.0], [11.5, 0.0], [12.5, 0.5], [25.0, 0.0], [40.0, 0.0]])
    target = 6.0
    aid = sc.add_agent((4.5, 2.0, 1.4), (0.0, 0.0, 0.0, 2.0), 1)
    sc.set_waypoints(aid, wps)
    sc.set_target_speed(aid, target)
    tr = ConditionTracker([EgoConditions(wps, np.array([target]))])
    x, v, seen_reach = 0.0, 2.0, False
    for k in range(60):
        v = min(9.0, v + 0.3)
        x += v * 0.1 * (3.0 if k == 30 else 1.0)      # one long jump: several waypoints in one step
        st = np.array([[x, 0.2, 0.0, v]])
        sc.set_states(np.array([aid], dtype=np.uint64), st)
        sc.step()
        r = sc.report(aid)
        tr.update(st)
        ts, mask = tr.target_speed()
        assert r.waypoints_reached == tr.kw[0], (k, r.waypoints_reached, tr.kw[0])
        assert r.has_target_speed == bool(mask[0]) and r.target_speed == ts[0]
        assert r.target_speed_ever_reached == (tr.ts_reached[0] > 0)
        seen_reach |= r.target_speed_ever_reached
    assert tr.kw[0] == len(wps) and seen_reach


def test_cruise_target_speed_is_the_tracks_top_speed_whatever_the_segment_does():
    """A car that brakes to a stop inside its segment (a red light) and drives
    on after it: a cruise target is its top speed over the whole clean track,
    not the recorded future speed Algorithm 3 would give (which says 'stop')."""
    seg = fake_segment(K=200, T=40, start=20)
    v = np.r_[np.full(30, 9.0), np.linspace(9.0, 0.0, 30), np.zeros(60), np.linspace(0.0, 12.0, 80)]
    seg.ego_track_states[:, 3] = v
    seg.states[0, :, 3] = v[20:60]
    rng = np.random.default_rng(1)
    every = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=1.0)
    for _ in range(20):
        c = make_conditions(seg, every, rng)
        assert c.kind == "TS" and c.speeds.tolist() == [12.0]
    never = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=0.0)
    lists = [make_conditions(seg, never, rng).speeds for _ in range(20)]
    assert all(len(s) > 1 and s.min() < 1.0 for s in lists), "Algorithm 3 follows the recorded stop"
    half = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=0.5)
    cruise = sum(make_conditions(seg, half, rng).speeds.tolist() == [12.0] for _ in range(1000))
    assert 430 < cruise < 570


def test_cruise_target_over_the_segment_is_reached_within_it():
    seg = fake_segment(K=200, T=40, start=20)
    v = np.r_[np.full(30, 9.0), np.linspace(9.0, 0.0, 30), np.zeros(60), np.linspace(0.0, 12.0, 80)]
    seg.ego_track_states[:, 3] = v
    seg.states[0, :, 3] = v[20:60]
    cfg = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=1.0, ts_cruise_over="segment")
    c = make_conditions(seg, cfg, np.random.default_rng(0))
    assert c.speeds.tolist() == [9.0], "the segment's own top speed, not the 12 m/s reached after it"


def test_cruise_targets_for_slowing_segments_only():
    seg = fake_segment(K=200, T=40, start=20)
    cfg = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=1.0, ts_cruise_over="slowing")
    rng = np.random.default_rng(0)
    assert len(make_conditions(seg, cfg, rng).speeds) > 1, "steady 10 m/s: Algorithm 3's list stays"
    v = np.r_[np.full(30, 9.0), np.linspace(9.0, 0.0, 30), np.zeros(60), np.linspace(0.0, 12.0, 80)]
    seg.ego_track_states[:, 3] = v
    seg.states[0, :, 3] = v[20:60]
    assert make_conditions(seg, cfg, rng).speeds.tolist() == [9.0], "brakes to a stop: the cruise target"


def slowing_scene(T=40, heading_turn=0.0):
    """An ego that brakes from 9 m/s to 3 m/s on a straight road (or while
    turning by heading_turn rad), with nothing else in the scene."""
    v = np.r_[np.full(10, 9.0), np.linspace(9.0, 3.0, 20), np.full(T - 30, 3.0)]
    x = np.cumsum(v) * 0.1
    h = np.r_[np.zeros(10), np.linspace(0.0, heading_turn, 20), np.full(T - 30, heading_turn)]
    ego = np.stack([x, np.zeros(T), h, v], 1)
    return SimpleNamespace(states=ego[None], mask=np.ones((1, T), dtype=bool), ego_index=0,
                           light_pos=np.zeros((0, 3)), light_states=np.zeros((T, 0), dtype=np.int8))


def with_agent(seg, state):
    seg.states = np.concatenate([seg.states, np.broadcast_to(state, (1,) + seg.states.shape[1:2] + (4,))])
    seg.mask = np.ones(seg.states.shape[:2], dtype=bool)
    return seg


def test_ahead_in_lane_in_the_egos_frame():
    """The one "ahead in the ego's lane" test of the sampling weights and the
    explained cruise targets, for an ego heading north-east (45 deg)."""
    h = np.pi / 4
    x, y = 10.0, -5.0

    def at(fwd, left, heading=h):
        return (x + fwd * np.cos(h) - left * np.sin(h), y + fwd * np.sin(h) + left * np.cos(h), heading)

    def ok(point, reach=30.0, lateral=1.8, same_way=np.pi / 6):
        return bool(ahead_in_lane(x, y, h, *point, reach, lateral, same_way))

    assert ok(at(20.0, 0.5)), "20 m ahead, half a metre left"
    assert not ok(at(0.5, 0.0)), "closer than 1 m"
    assert not ok(at(-5.0, 0.0)), "behind"
    assert not ok(at(31.0, 0.0)), "beyond the reach"
    assert not ok(at(20.0, 2.0)) and not ok(at(20.0, -2.0)), "the next lane, either side"
    assert not ok(at(20.0, 0.0, h + np.pi)), "oncoming"
    assert ok(at(20.0, 0.0, h + 0.4), same_way=np.pi / 4) and not ok(at(20.0, 0.0, h + 0.6), same_way=np.pi / 6)
    # broadcasting: egos [F, 1] against points [L] give [F, L]
    ex, ey, eh = np.array([[x], [x - 100.0]]), np.array([[y], [y]]), np.array([[h], [h]])
    px, py, ph = (np.array(v) for v in zip(at(20.0, 0.0), at(40.0, 0.0)))
    got = ahead_in_lane(ex, ey, eh, px, py, ph, 30.0, 1.8, np.pi / 6)
    assert got.shape == (2, 2) and got.tolist() == [[True, False], [False, False]]


def test_slowing_explained_by_what_the_ego_can_see():
    """Cruise targets (ts_cruise_over="explained") only where the slowing has a
    visible cause; an unexplained one keeps Algorithm 3's recorded speeds."""
    assert not slowing_explained(slowing_scene()), "straight road, nothing ahead"
    assert slowing_explained(slowing_scene(heading_turn=0.8)), "a 46 deg turn"
    assert not slowing_explained(slowing_scene(heading_turn=0.2)), "a bend of 11 deg"
    red = slowing_scene()
    red.light_pos = np.array([[30.0, 0.5, 0.0]])
    red.light_states = np.full((40, 1), 1, dtype=np.int8)
    assert slowing_explained(red), "a red stop line 30 m ahead of the braking ego"
    red.light_states[:] = 3
    assert not slowing_explained(red), "the same line green"
    red.light_states[:] = 1
    red.light_pos = np.array([[30.0, 0.5, np.pi]])
    assert not slowing_explained(red), "a red line of the opposite direction"
    assert slowing_explained(with_agent(slowing_scene(), [20.0, 0.3, 0.0, 0.0])), "a standing car ahead in the lane"
    assert not slowing_explained(with_agent(slowing_scene(), [20.0, 4.0, 0.0, 0.0])), "standing in the next lane"
    assert not slowing_explained(with_agent(slowing_scene(), [-10.0, 0.0, 0.0, 0.0])), "standing behind"
    assert not slowing_explained(with_agent(slowing_scene(), [60.0, 0.0, 0.0, 0.0])), "too far ahead"
    seg = slowing_scene()
    seg.light_pos = np.array([[30.0, 0.5, 0.0]])
    seg.light_states = np.full((40, 1), 1, dtype=np.int8)
    track = seg.states[0]
    seg.ego_track_states, seg.ego_track_frames = track, np.arange(40, dtype=np.int32)
    seg.ego_track_flags, seg.frames = np.zeros(40, dtype=np.uint8), np.arange(40, dtype=np.int32)
    cfg = ConditionConfig(strategy="sampled", p_c=1.0, mix=(0, 1, 0), p_ts_cruise=1.0, ts_cruise_over="explained")
    assert make_conditions(seg, cfg, np.random.default_rng(0)).speeds.tolist() == [9.0], "red ahead: cruise target"
    seg.light_states[:] = 3
    assert len(make_conditions(seg, cfg, np.random.default_rng(0)).speeds) > 1, "unexplained: Algorithm 3's list"


def test_loss_settings_of_a_recipe_reach_the_loss():
    """Every loss setting train.py records in a recipe (e.g. --sigma-heading)
    is what the rollout's LossConfig uses; unset ones keep the defaults."""
    from citra_train.rollout import LossConfig
    from citra_train.train import loss_config
    lc = loss_config({"sigma_heading": 0.05, "sigma_pos": 0.4, "offroad_weight": 1000.0, "turn_weight": 3.0})
    assert (lc.sigma_heading, lc.sigma_pos, lc.offroad_weight) == (0.05, 0.4, 1000.0)
    assert lc.p_prior == LossConfig().p_prior
    assert loss_config({}).sigma_heading == LossConfig().sigma_heading == 0.1


def test_condition_settings_of_a_recipe_reach_the_conditions():
    """--ts-dt-max (and the cruise settings) recorded in a recipe are what
    the sampled conditions use; unset ones keep ConditionConfig's defaults."""
    from citra_train.conditions import ConditionConfig
    from citra_train.train import condition_config
    c = condition_config({"ts_dt_max": 80, "ts_cruise": 0.7, "ts_cruise_over": "slowing"}, "sampled")
    assert (c.dt_min, c.dt_max, c.p_ts_cruise, c.ts_cruise_over) == (10, 80, 0.7, "slowing")
    d = condition_config({}, "sampled")
    assert (d.dt_max, d.p_ts_cruise) == (ConditionConfig().dt_max, 0.0) == (40, 0.0)

