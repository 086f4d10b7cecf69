"""TorchDriveEnv's reward and waypoint bookkeeping (pure, always runs)."""
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval.metrics import TDEReward  # noqa: E402


def test_movement_bonus_cutoff():
    r = TDEReward([(0, 0), (100, 0)], distance_cutoff=0.25)
    assert r.step((0, 0, 0), (0.3, 0, 0))[0] == pytest.approx(1.0)
    assert r.step((0, 0, 0), (0.2, 0, 0))[0] == pytest.approx(0.0)
    r5 = TDEReward([(0, 0), (100, 0)], distance_cutoff=0.5)
    assert r5.step((0, 0, 0), (0.3, 0, 0))[0] == 0.0


def test_heading_penalty():
    r = TDEReward([(0, 0), (100, 0)], distance_cutoff=0.25)
    got, _ = r.step((0, 0, 0.0), (1.0, 0, 0.1))
    assert got == pytest.approx(1.0 - 25.0 * (1 - math.cos(0.1)))


def test_waypoints_start_at_index_1_within_3m_and_advance():
    wps = [(0, 0), (10, 0), (20, 0)]
    r = TDEReward(wps, distance_cutoff=0.25)
    assert r.current == (10.0, 0.0)
    # passing near waypoint 0 gives nothing: the first target is index 1
    rew, hit = r.step((0, 0, 0), (0.1, 0, 0))
    assert not hit
    rew, hit = r.step((6, 0, 0), (7.1, 0, 0))       # 2.9 m from (10, 0)
    assert hit and rew == pytest.approx(101.0)
    assert r.reached == 1 and r.current == (20.0, 0.0) and r.remaining() == [(20.0, 0.0)]
    rew, hit = r.step((16, 0, 0), (17.0, 0, 0))     # exactly 3 m: not reached (strict <)
    assert not hit
    rew, hit = r.step((17, 0, 0), (19.0, 0, 0))
    assert hit and r.current is None
    rew, hit = r.step((19, 0, 0), (20.0, 0, 0))     # no waypoints left
    assert not hit and rew == pytest.approx(1.0)
    assert r.reached == 2
    assert r.total == pytest.approx(0 + 101 + 1 + 101 + 1)
