"""The training-only fast paths of the model compute the same function as
the graph that is exported."""
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train.model import Core, ModelConfig  # noqa: E402


def test_channels_last_conv1_equals_nchw_forward_and_backward():
    torch.manual_seed(0)
    core = Core(ModelConfig())
    bv = (torch.rand(5, 9, 64, 64) > 0.7).float()
    y_fast = core.conv1_apply(bv)
    y_ref = core.conv1(bv)
    assert y_fast.shape == y_ref.shape
    assert torch.allclose(y_fast, y_ref, atol=1e-5)
    g = torch.randn_like(y_ref)
    (gw_fast, gb_fast) = torch.autograd.grad((y_fast * g).sum(), [core.conv1.weight, core.conv1.bias])
    (gw_ref, gb_ref) = torch.autograd.grad((y_ref * g).sum(), [core.conv1.weight, core.conv1.bias])
    assert torch.allclose(gw_fast, gw_ref, rtol=1e-4, atol=1e-4)
    assert torch.allclose(gb_fast, gb_ref, rtol=1e-4, atol=1e-4)
    assert not torch.allclose(core.conv1_apply(bv.flip(-1)), y_ref, atol=1e-3)   # the comparison can fail


def test_widening_conv1_for_a_new_plane_keeps_what_the_model_computes():
    """train.py --lane-centres 1 on a run trained without the plane: conv1
    gets a zero-weight input plane, so actions and states are those of the
    narrow model whatever the new plane holds; Adam's moments and the
    weight average are widened alike, and the new plane's weights learn."""
    from citra_train.train import build_core, widen_input
    torch.manual_seed(1)
    core, opt = build_core(ModelConfig(), "cpu")
    bv = (torch.rand(4, 9, 64, 64) > 0.7).float()
    h, v, ts, m = torch.randn(4, 128) * 0.3, torch.rand(4, 1) * 10, torch.rand(4, 1) * 10, torch.ones(4, 1)
    z = torch.randn(4, 4)
    core.step(bv, h, v, ts, m, z=z)[0].sum().backward()
    opt.step()                                                   # Adam has moments now
    ck = {"ema": {k: t.clone() for k, t in core.state_dict().items()}}
    wide, wopt, cfg = widen_input(core, opt, core.cfg, ("lane_centres",), "cpu", ck)
    assert cfg.in_channels == 10 and cfg.extra_channels == ("lane_centres",)
    assert cfg.channels(["a"] * 9)[-1] == "lane_centres"
    extra = (torch.rand(4, 1, 64, 64) > 0.5).float()
    a0, h0, _ = core.step(bv, h, v, ts, m, z=z)
    a1, h1, _ = wide.step(torch.cat([bv, extra], 1), h, v, ts, m, z=z)
    assert torch.allclose(a0, a1, atol=1e-6) and torch.allclose(h0, h1, atol=1e-6)
    assert ck["ema"]["conv1.weight"].shape == (16, 10, 4, 4)
    st = wopt.state[wide.conv1.weight]
    assert st["exp_avg"].shape == (16, 10, 4, 4) and float(st["exp_avg"][:, 9].abs().sum()) == 0.0
    old_v = opt.state[core.conv1.weight]["exp_avg_sq"]
    assert old_v.shape == (16, 9, 4, 4)                          # the old optimiser is left alone
    assert torch.equal(st["exp_avg_sq"][:, :9], old_v)
    assert torch.allclose(st["exp_avg_sq"][:, 9], old_v.mean(1))  # the new plane's steps start at a normal size
    wopt.zero_grad()
    wide.step(torch.cat([bv, extra], 1), h, v, ts, m, z=z)[0].sum().backward()
    wopt.step()
    assert float(wide.conv1.weight[:, 9].abs().sum()) > 0       # the new plane's weights move


def test_learning_rate_schedule_warms_up_then_ends_at_its_floor():
    from citra_train.train import lr_at
    base = 1e-3
    assert lr_at(0.0, base) == pytest.approx(0.05 * base)
    assert lr_at(0.02, base) == pytest.approx(base)
    for floor in (0.1, 0.01):
        assert lr_at(1.0, base, floor) == pytest.approx(floor * base)
        rates = [lr_at(f / 100, base, floor) for f in range(2, 101)]
        assert all(a >= b for a, b in zip(rates, rates[1:])), "the cosine only goes down"
    # a lower floor, given late in a budget, drops the rate at once (what a resumed cool-down phase does)
    assert lr_at(0.97, base, 0.01) < 0.2 * lr_at(0.97, base, 0.1)


def test_auxiliary_weights_rise_geometrically_over_their_warm_up_then_stay_whole():
    from citra_train.train import aux_scale_at
    assert aux_scale_at(0.0, None) == 1.0 and aux_scale_at(0.3, 0.0) == 1.0   # no warm-up: full weight at once
    assert aux_scale_at(0.0, 0.5) == pytest.approx(1e-3)
    assert aux_scale_at(0.25, 0.5) == pytest.approx(10 ** -1.5)              # halfway in log space
    assert aux_scale_at(0.5, 0.5) == 1.0 and aux_scale_at(0.9, 0.5) == 1.0
    shares = [aux_scale_at(f / 100, 0.5) for f in range(0, 60)]
    assert all(a < b for a, b in zip(shares[:50], shares[1:51])), "it only rises during the warm-up"
