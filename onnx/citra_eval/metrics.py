"""Metric functions (pure numpy; the reach rules' constants are the library's contract).

In-distribution (the paper's Tables 1-2), per segment with K samples:
- ADE: mean displacement to the recording over steps 1..T-1 (step 0 is the
  observed state), averaged over samples; minADE: the best sample's ADE.
- FDE: displacement at the last step; minFDE: the best sample's.
- miss: a sample is a miss when it is ever more than 2 m from the recording
  (the rate is over samples).
- MFD: the largest distance between two samples' final positions.
- waypoint reached: the sample's box centre came within 2 m of the condition
  point at some step >= 1; target speed reached: |v - v*| <= 1 m/s at some
  step >= 1 (the library's own rules, R = 2 m and eps_v = 1 m/s).

Out of domain: TorchDriveEnv's waypoint rule (within 3 m of the current
waypoint, which starts at index 1) and its per-step reward.
"""
from __future__ import annotations

import math

import numpy as np

from citra import contract
from citra.torchdrive import TDEReward as _TDEReward

MISS_THRESHOLD = 2.0
WAYPOINT_RADIUS = contract()["waypoint_radius"]
SPEED_EPS = contract()["target_speed_tolerance"]


def displacement(pred_xy: np.ndarray, gt_xy: np.ndarray) -> np.ndarray:
    """pred [K, T, 2], gt [T, 2] -> [K, T] distances."""
    return np.linalg.norm(np.asarray(pred_xy)[..., :2] - np.asarray(gt_xy)[None, :, :2], axis=-1)


def segment_metrics(pred: np.ndarray, gt: np.ndarray, waypoint=None, target_speed=None) -> dict:
    """pred [K, T, >=2] (x, y[, heading, speed]) samples, gt [T, >=2].

    Returns per-segment values: ADE, minADE, FDE, minFDE, miss (fraction of
    samples), MFD, and when given, waypoint/target-speed reach (fraction of
    samples)."""
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    err = displacement(pred[..., :2], gt[..., :2])          # [K, T]
    ade = err[:, 1:].mean(axis=1)
    fde = err[:, -1]
    fin = pred[:, -1, :2]
    mfd = float(np.max(np.linalg.norm(fin[:, None] - fin[None], axis=-1))) if len(fin) > 1 else 0.0
    out = {"ADE": float(ade.mean()), "minADE": float(ade.min()), "FDE": float(fde.mean()),
           "minFDE": float(fde.min()), "miss_rate": float((err.max(axis=1) > MISS_THRESHOLD).mean()),
           "MFD": mfd}
    if waypoint is not None:
        d = np.linalg.norm(pred[:, 1:, :2] - np.asarray(waypoint)[None, None, :2], axis=-1)
        out["waypoint_reach_rate"] = float((d <= WAYPOINT_RADIUS).any(axis=1).mean())
    if target_speed is not None:
        out["target_speed_reach_rate"] = float(speed_reached(pred[:, 1:, 3], target_speed).mean())
    return out


def speed_reached(speeds: np.ndarray, target: float, eps: float = SPEED_EPS) -> np.ndarray:
    """speeds [..., T] -> bool [...]: within eps of target at some step."""
    return (np.abs(np.asarray(speeds) - float(target)) <= eps).any(axis=-1)


def mean_and_se(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return float("nan"), float("nan")
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0
    return float(v.mean()), se


# --- oriented boxes -----------------------------------------------------------

def box_corners(x, y, heading, length, width) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2.0, width / 2.0
    pts = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    rot = np.array([[c, -s], [s, c]])
    return pts @ rot.T + np.array([x, y])


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test on two convex quads [4, 2]."""
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


# --- TorchDriveEnv ------------------------------------------------------------

# TorchDriveEnv's reward and waypoint bookkeeping live in the citra package
# (citra.torchdrive.TDEReward), shared with the Gymnasium environment citra.gym.
TDEReward = _TDEReward
