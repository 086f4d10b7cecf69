"""Torch mirror of src/kinematics.rs (the kinematic bicycle model).

State [..., 4] = (x, y, heading, speed): box centre, radians CCW from +x, m/s.
Action [..., 2] = (acceleration m/s^2, steering = slip angle of the velocity
at the box centre, radians). lr = box centre -> rear axle.

    v'   = clamp(v + alpha dt, 0, max_speed)      (no reversing)
    x'   = x + v' cos(psi + beta) dt
    y'   = y + v' sin(psi + beta) dt
    psi' = wrap(psi + v' / lr sin(beta) dt)

tests/golden/kinematics.json keeps this file and the Rust code equal
(onnx/tests/test_train_kinematics.py).
"""
from __future__ import annotations

import math

import torch

from citra import contract

DT = contract()["dt"]    # the runtime's step (s)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wraps into (-pi, pi] like geometry::wrap_angle (Rust's % is fmod)."""
    two_pi = 2.0 * math.pi
    r = torch.fmod(a, two_pi)
    r = torch.where(r <= -math.pi, r + two_pi, r)
    r = torch.where(r > math.pi, r - two_pi, r)
    return r


def step(state: torch.Tensor, action: torch.Tensor, lr: torch.Tensor, dt: float = DT,
         max_speed: float = 40.0, wrap: bool = True) -> torch.Tensor:
    """One step; differentiable (except at the speed clamp's edges).
    `wrap=False` leaves the heading unwrapped (smoother for losses)."""
    x, y, psi, v = state.unbind(-1)
    acc, steer = action.unbind(-1)
    v1 = torch.clamp(v + acc * dt, 0.0, max_speed)
    d = psi + steer
    x1 = x + v1 * torch.cos(d) * dt
    y1 = y + v1 * torch.sin(d) * dt
    psi1 = psi + v1 / lr * torch.sin(steer) * dt
    if wrap:
        psi1 = wrap_angle(psi1)
    return torch.stack([x1, y1, psi1, v1], -1)


def inverse(s0: torch.Tensor, s1: torch.Tensor, lr: torch.Tensor, dt: float = DT) -> torch.Tensor:
    """The action taking s0 to s1 in one step (where speeds stay positive)."""
    acc = (s1[..., 3] - s0[..., 3]) / dt
    turn = wrap_angle(s1[..., 2] - s0[..., 2])
    moving = s1[..., 3] > 1e-6
    safe_v = torch.where(moving, s1[..., 3], torch.ones_like(s1[..., 3]))
    steer = torch.asin(torch.clamp(turn * lr / (safe_v * dt), -1.0, 1.0))
    steer = torch.where(moving, steer, torch.zeros_like(steer))
    return torch.stack([acc, steer], -1)


def inverse_np(s0, s1, lr, dt: float = DT):
    """numpy convenience wrapper of `inverse` (float64)."""
    import numpy as np
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))
    return inverse(t(s0), t(s1), t(lr), dt).numpy()
