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
