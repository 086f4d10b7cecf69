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
