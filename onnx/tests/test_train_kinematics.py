"""The torch kinematics mirror equals src/kinematics.rs on the shared golden
vectors (tests/golden/kinematics.json, also checked by tests/kinematics_golden.rs)."""
import json
import math
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train import kinematics as K  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GOLD = json.loads((ROOT / "tests/golden/kinematics.json").read_text())


def _cases():
    c = GOLD["cases"]
    t = lambda k: torch.tensor([x[k] for x in c], dtype=torch.float64)
    return t("state"), t("action"), torch.tensor([x["lr"] for x in c], dtype=torch.float64), t("next"), t("inverse")


def test_step_matches_golden():
    s, a, lr, nxt, _ = _cases()
    out = K.step(s, a, lr, GOLD["dt"], GOLD["max_speed"])
    err = (out - nxt).abs()
    err[:, 2] = K.wrap_angle(out[:, 2] - nxt[:, 2]).abs()
    assert err.max().item() < 1e-6, err.max(0)


def test_inverse_matches_golden():
    s, _, lr, nxt, inv = _cases()
    out = K.inverse(s, nxt, lr, GOLD["dt"])
    assert (out - inv).abs().max().item() < 1e-6


def test_step_float32_close():
    s, a, lr, nxt, _ = _cases()
    out = K.step(s.float(), a.float(), lr.float(), GOLD["dt"], GOLD["max_speed"]).double()
    rel = (out[:, :2] - nxt[:, :2]).abs() / (1 + nxt[:, :2].abs())
    assert rel.max().item() < 1e-5


def test_wrap_angle():
    x = torch.tensor([3 * math.pi, -math.pi, math.pi, -0.5, 7.0], dtype=torch.float64)
    w = K.wrap_angle(x)
    assert w[0].item() == pytest.approx(math.pi)
    assert w[1].item() == pytest.approx(math.pi)
    assert w[2].item() == pytest.approx(math.pi)
    assert w[3].item() == pytest.approx(-0.5)
    assert w[4].item() == pytest.approx(7.0 - 2 * math.pi)


def test_gradients_flow():
    s = torch.tensor([[0.0, 0.0, 0.3, 5.0]], dtype=torch.float64)
    a = torch.tensor([[1.0, 0.1]], dtype=torch.float64, requires_grad=True)
    K.step(s, a, torch.tensor([1.5], dtype=torch.float64)).sum().backward()
    assert torch.isfinite(a.grad).all() and a.grad.abs().sum() > 0
