"""Evaluation metrics on hand-made trajectories (pure numpy, always runs)."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval import metrics as M  # noqa: E402


def line(T, vx=1.0, y=0.0, speed=None):
    s = np.zeros((T, 4))
    s[:, 0] = vx * np.arange(T)        # vx metres per step
    s[:, 1] = y
    s[:, 3] = vx * 10 if speed is None else speed
    return s


def test_perfect_prediction_is_zero():
    gt = line(40)
    m = M.segment_metrics(np.stack([gt, gt]), gt)
    for k in ("ADE", "minADE", "FDE", "minFDE", "miss_rate", "MFD"):
        assert m[k] == 0.0


def test_constant_offsets():
    gt = line(11)
    a = gt.copy(); a[1:, 1] += 1.0          # 1 m lateral from step 1 on
    b = gt.copy(); b[1:, 1] += 3.0          # 3 m lateral: a miss
    m = M.segment_metrics(np.stack([a, b]), gt)
    assert m["ADE"] == pytest.approx(2.0)       # mean of 1 and 3 (step 0 excluded)
    assert m["minADE"] == pytest.approx(1.0)
    assert m["FDE"] == pytest.approx(2.0)
    assert m["minFDE"] == pytest.approx(1.0)
    assert m["miss_rate"] == pytest.approx(0.5)
    assert m["MFD"] == pytest.approx(2.0)       # final positions 2 m apart


def test_ade_excludes_observed_step_and_fde_is_last():
    gt = line(5)
    p = gt.copy()
    p[:, 0] += np.array([10.0, 1.0, 1.0, 1.0, 2.0])   # step 0 error must not count
    m = M.segment_metrics(p[None], gt)
    assert m["ADE"] == pytest.approx((1 + 1 + 1 + 2) / 4)
    assert m["FDE"] == pytest.approx(2.0)
    assert m["miss_rate"] == 1.0   # 10 m at step 0 > 2 m: the miss rule looks at every step, as in the paper


def test_miss_threshold_is_strict():
    gt = line(3)
    p = gt.copy(); p[:, 1] += 2.0
    assert M.segment_metrics(p[None], gt)["miss_rate"] == 0.0
    p[:, 1] += 1e-6
    assert M.segment_metrics(p[None], gt)["miss_rate"] == 1.0


def test_mfd_is_max_pairwise():
    gt = line(3)
    ps = np.stack([gt.copy() for _ in range(3)])
    ps[0, -1, :2] = (0, 0); ps[1, -1, :2] = (3, 4); ps[2, -1, :2] = (1, 0)
    assert M.segment_metrics(ps, gt)["MFD"] == pytest.approx(5.0)
    assert M.segment_metrics(ps[:1], gt)["MFD"] == 0.0


def test_reach_rates():
    gt = line(10, speed=5.0)
    p = gt.copy()
    p[:, 3] = np.linspace(0, 9, 10)     # passes 5 m/s
    q = gt.copy(); q[:, 1] += 2.5       # never within 2 m of the waypoint
    q[:, 3] = 0.0
    m = M.segment_metrics(np.stack([p, q]), gt, waypoint=gt[-1, :2], target_speed=5.0)
    assert m["waypoint_reach_rate"] == pytest.approx(0.5)
    assert m["target_speed_reach_rate"] == pytest.approx(0.5)
    # reach is checked from step 1 on: a start already at the target does not count
    r = gt.copy(); r[:, 3] = 20.0; r[0, 3] = 5.0
    assert M.segment_metrics(r[None], gt, target_speed=5.0)["target_speed_reach_rate"] == 0.0


def test_boxes_overlap():
    a = M.box_corners(0, 0, 0, 4, 2)
    assert M.boxes_overlap(a, M.box_corners(3.9, 0, 0, 4, 2))
    assert not M.boxes_overlap(a, M.box_corners(4.1, 0, 0, 4, 2))
    # rotated 45 degrees, corner-to-corner diagonal clearance
    assert not M.boxes_overlap(a, M.box_corners(3.5, 2.5, math.pi / 4, 2, 1))
    assert M.boxes_overlap(a, M.box_corners(0, 0, math.pi / 2, 4, 2))


def test_mean_and_se():
    mu, se = M.mean_and_se([1.0, 3.0])
    assert mu == 2.0 and se == pytest.approx(1.0)
    assert M.mean_and_se([2.0]) == (2.0, 0.0)
