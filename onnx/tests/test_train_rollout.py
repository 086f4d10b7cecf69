"""A few closed-loop steps on real dataset segments through libcitra: losses
are finite, gradients reach the encoder, prior rollouts have the right shape,
and the evaluation runs (skips without torch, the library or the dataset)."""
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train import render as R  # noqa: E402


@pytest.fixture(scope="module")
def pool():
    try:
        R.Citra()
    except R.CitraError as e:
        pytest.skip(str(e))
    from citra_train.data import SegmentPool
    try:
        return SegmentPool("val", max_shards=1, log=lambda m: None)
    except Exception as e:  # no dataset here
        pytest.skip(f"no dataset: {e}")


def small_core():
    from citra_train.model import Core, ModelConfig
    torch.manual_seed(0)
    return Core(ModelConfig(conv_channels=(4, 8, 8), embed=16, recurrent=16, latent=2, dec_hidden=16,
                            film_hidden=8, post_hidden=8))


def test_posterior_rollout_trains(pool):
    from citra_train.conditions import ConditionConfig, make_conditions
    from citra_train.data import SceneBatch
    from citra_train.rollout import LossConfig, rollout
    segs = pool.fixed(3)
    b = SceneBatch(segs, pool.maps, T=8)
    rng = np.random.default_rng(0)
    conds = [make_conditions(s, ConditionConfig(strategy="sampled", p_c=1.0), rng) for s in segs]
    core = small_core()
    r = rollout(core, b, conds, "posterior", T=8, loss_cfg=LossConfig(), prior_mask=np.array([False, True, False]))
    loss = r["nll_pos"] + r["nll_heading"] + r["nll_speed"] + r["kl_fb"]
    assert torch.isfinite(loss)
    loss.backward()
    assert core.conv1.weight.grad.abs().sum() > 0
    assert r["pred"].shape == (3, 8, 4)
    assert np.allclose(r["pred"][:, 0], b.ego_gt()[:, 0])


def test_prior_rollout_and_eval(pool):
    from citra_train.evaluate import evaluate
    core = small_core()
    ev = evaluate(core, pool, pool.maps, n_segments=2, samples=2, T=6, log=lambda m: None,
                  cond_sets={"-": (False, False), "W/TS": (True, True)})
    for k in ("-", "W/TS"):
        assert np.isfinite(ev[k]["ADE"]) and 0 <= ev[k]["miss_rate"] <= 1


def _conv1_grad(pool, render_wrapper=None):
    """conv1's weight gradient of one posterior rollout on 4 fixed segments.
    `render_wrapper(render)` may replace SceneBatch.render for a reference."""
    from citra_train.conditions import ConditionConfig, make_conditions
    from citra_train.data import SceneBatch
    from citra_train.rollout import LossConfig, rollout
    segs = pool.fixed(4)
    b = SceneBatch(segs, pool.maps, T=12)
    if render_wrapper is not None:
        b.render = render_wrapper(b.render)
    rng = np.random.default_rng(1)
    conds = [make_conditions(s, ConditionConfig(strategy="sampled", p_c=1.0), rng) for s in segs]
    core = small_core()
    torch.manual_seed(3)
    r = rollout(core, b, conds, "posterior", T=12, loss_cfg=LossConfig(p_perturb=0.0))
    (r["nll_pos"] + r["nll_heading"] + r["nll_speed"] + r["kl_fb"]).backward()
    return {n: p.grad.clone() for n, p in core.named_parameters() if p.grad is not None}


def test_conv1_gradient_sees_every_step(pool):
    """The birdview autograd saves for conv1 must be the one of its own step.
    Reference: a private copy of every render. A shared buffer (the defect
    that trained every model before this test) must visibly differ, so the
    comparison can fail."""
    def copying(render):
        return lambda t, s: np.array(render(t, s), copy=True)

    def shared(render):
        buf = {}

        def f(t, s):
            out = render(t, s)
            if "b" not in buf:
                buf["b"] = np.empty_like(out)
            buf["b"][...] = out
            return buf["b"]
        return f

    from citra_train.model import Core

    def rel(a, b):
        n = float(b.norm())
        return float((a - b).norm()) / n if n > 0 else float(a.norm())

    try:
        for fast in (True, False):              # channels-last training path and the plain NCHW conv
            Core.fast_conv1 = fast
            got = _conv1_grad(pool)
            ref = _conv1_grad(pool, copying)
            for name in ref:
                assert rel(got[name], ref[name]) < 1e-5, (fast, name)
        bad = _conv1_grad(pool, shared)         # NCHW conv keeps the shared buffer itself
        assert rel(bad["conv1.weight"], ref["conv1.weight"]) > 1e-2
    finally:
        Core.fast_conv1 = True
