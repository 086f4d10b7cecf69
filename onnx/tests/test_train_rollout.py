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


def test_scene_batch_renders_every_agent_where_its_segment_has_it(pool):
    """SceneBatch.render (states prepared once per batch) against each
    segment's scene set by hand, frame by frame: absent agents parked, the
    ego where the rollout put it, speeds clipped; equal bit for bit."""
    from citra_train.data import SceneBatch
    from citra_train.render import PARK_X, PARK_Y, RenderScene
    with_absent = [s for s in pool.fixed(200) if (~s.mask[:, :10]).any()]
    segs = with_absent[:2] + pool.fixed(1)
    b = SceneBatch(segs, pool.maps, T=10)
    rng = np.random.default_rng(4)
    egos = b.ego_gt() + rng.normal(0.0, 0.5, (3, b.T, 4))
    egos[0, :, 3] = -1.0                               # a negative speed is clipped to 0
    hand = []
    for s in segs:
        sc = RenderScene(pool.maps.get(s.map_path))
        hand.append((sc, sc.add_agents(s.length, s.width, s.lr, np.zeros((len(s.length), 4)))))
    absent = 0
    for t in range(b.T):
        got = b.render(t, egos[:, t])
        for k, (s, (sc, ids)) in enumerate(zip(segs, hand)):
            st = s.states[:, t].copy()
            st[~s.mask[:, t]] = (PARK_X, PARK_Y, 0.0, 0.0)
            absent += int((~s.mask[:, t]).sum())
            st[s.ego_index] = egos[k, t]
            st[:, 3] = np.clip(st[:, 3], 0.0, 200.0)
            li = b.lightmaps[k]
            if len(li) and s.light_states[t].size:
                sc.set_lights(np.where(li >= 0, s.light_states[t][np.maximum(li, 0)], 0))
            sc.set_states(ids, st)
            want = sc.render(ids[s.ego_index:s.ego_index + 1])[0]
            assert np.array_equal(got[k], want), (k, t)
            seen_ids, seen = b.scenes[k].scene.agent_states()
            assert np.array_equal(seen_ids, b.ids[k]) and np.array_equal(seen, st), (k, t)
    assert absent > 0, "some agent is absent from some frame: parking is tested"


def test_box_corners_match_the_rendered_ego_box(pool):
    """box_corners_px puts the corners where libcitra draws the ego: render
    the ego at s_next into a view centred on s_prev (a second agent at
    s_prev carries the view) and check the ego channel around each corner."""
    from citra_train.rollout import box_corners_px
    seg = pool.fixed(1)[0]
    s_prev = seg.states[seg.ego_index, 0].astype(np.float64)
    psi = s_prev[2]
    # 3 m ahead, 1 m to the left, turned by 0.3 rad
    s_next = s_prev + np.array([3 * np.cos(psi) - np.sin(psi), 3 * np.sin(psi) + np.cos(psi), 0.3, 0.0])
    L, W = 4.6, 1.9
    from citra_train.render import RenderScene
    sc = RenderScene(pool.maps.get(seg.map_path))
    ids = sc.add_agents([L, L], [W, W], [1.4, 1.4], np.stack([s_prev, s_next]))
    bv = sc.render(ids[:1])[0]       # the view of agent 0 (at s_prev); agent 1 is in "other_agents"
    other = bv[2]
    cp = box_corners_px(torch.tensor(s_prev[None]), torch.tensor(s_next[None]), torch.tensor([L]), torch.tensor([W]))[0]
    centre = cp.mean(0)
    for c in cp:
        inside = centre + 0.85 * (c - centre)        # just inside the corner: covered
        outside = centre + 1.25 * (c - centre)       # just outside: empty
        assert other[int(inside[1]), int(inside[0])] > 0.5, (c, inside)
        assert other[int(outside[1]), int(outside[0])] < 0.5, (c, outside)


def test_offroad_penalty_pushes_back_onto_the_road():
    from citra_train.rollout import offroad_penalty
    drivable = torch.zeros(1, 64, 64)
    drivable[:, :, 20:44] = 1.0                                  # a vertical road, columns 20-43
    on = torch.tensor([[[30.0, 30.0], [34.0, 30.0], [34.0, 38.0], [30.0, 38.0]]])
    assert float(offroad_penalty(drivable, on)) == 0.0
    off = (on + torch.tensor([12.0, 0.0])).requires_grad_(True)   # right corners at column 46: off the road
    pen = offroad_penalty(drivable, off)
    pen.backward()
    assert float(pen) > 0 and float(off.grad[0, :, 0].sum()) > 0  # descending the gradient moves left (onto the road)


def test_collision_penalty_pushes_away_from_another_box():
    from citra_train.rollout import collision_penalty
    others = torch.zeros(1, 64, 64)
    others[:, 20:28, 30:34] = 1.0                                # another car ahead: rows 20-27
    far = torch.tensor([[[32.0, 40.0], [32.0, 44.0]]])           # 12 px (7 m) behind it
    assert float(collision_penalty(others, far)) == 0.0
    near = torch.tensor([[[32.0, 29.0], [32.0, 33.0]]]).requires_grad_(True)   # front point 1 px behind its rear
    pen = collision_penalty(others, near)
    pen.backward()
    assert float(pen) > 0 and float(near.grad[0, :, 1].sum()) < 0  # descending the gradient moves back (row up)


def test_redlight_penalty_is_felt_only_near_a_red_line():
    from citra_train.rollout import redlight_penalty
    red = torch.zeros(1, 64, 64)
    red[:, 30:32, 24:40] = 1.0                                   # a red stop line across the lane at rows 30-31
    before = torch.tensor([[[28.0, 40.0], [32.0, 40.0], [36.0, 40.0]]])   # front 9 px (5 m) before it
    assert float(redlight_penalty(red, before)) == 0.0
    close = torch.tensor([[[28.0, 33.0], [32.0, 33.0], [36.0, 33.0]]]).requires_grad_(True)
    pen = redlight_penalty(red, close)
    pen.backward()
    assert float(pen) > 0 and float(close.grad[0, :, 1].sum()) < 0   # pushed back: away from the line

def test_oncoming_penalty_pushes_out_of_a_lane_running_against_the_box():
    from citra_train.rollout import oncoming_penalty
    oncoming = torch.zeros(1, 64, 64)
    oncoming[:, :, :26] = 1.0                                    # the lane left of column 26 runs against the ego
    own = torch.tensor([[[28.0, 30.0], [31.0, 30.0], [31.0, 38.0], [28.0, 38.0]]])   # left corners 2 px (1.2 m) off it
    assert float(oncoming_penalty(oncoming, own)) == 0.0
    over = (own - torch.tensor([3.0, 0.0])).requires_grad_(True)  # left corners 1 px inside it
    pen = oncoming_penalty(oncoming, over)
    pen.backward()
    assert float(pen) > 0 and float(over.grad[0, :, 0].sum()) < 0  # descending the gradient moves right (back)


def test_overshoot_penalty_is_felt_only_past_where_the_recording_comes_to_rest():
    from citra_train.rollout import REST_MARGIN_M, overshoot_penalty, rest_points
    T = 20
    gt = np.zeros((3, T, 4))
    gt[0, :, 0] = np.minimum(np.arange(T), 10) * 0.5          # drives east at 5 m/s, rests at x = 5 from frame 10
    gt[0, :, 3] = np.where(np.arange(T) < 10, 5.0, 0.0)
    gt[1, :, 0], gt[1, :, 3] = np.arange(T) * 0.5, 5.0          # never rests
    gt[2, :, 1], gt[2, :, 2] = 7.0, np.pi / 2                   # stands throughout, heading north
    xy, d, has = rest_points(gt)
    assert has.tolist() == [True, False, True]
    np.testing.assert_allclose(xy[0], [5.0, 0.0])
    np.testing.assert_allclose(xy[2], [0.0, 7.0])
    np.testing.assert_allclose(d[2], [0.0, 1.0], atol=1e-12)
    xy, d, has = (torch.as_tensor(a, dtype=torch.float32) for a in (xy, d, has))
    short = torch.tensor([[4.0, 0.0, 0.0, 1.0], [90.0, 0.0, 0.0, 5.0], [0.0, 7.0 + REST_MARGIN_M / 2, 0.0, 0.0]])
    assert float(overshoot_penalty(short, xy, d, has)) == 0.0    # short of rest, never resting, within the margin
    past = torch.tensor([[6.3, 0.4, 0.0, 1.0], [90.0, 0.0, 0.0, 5.0], [0.0, 7.0, 0.0, 0.0]], requires_grad=True)
    pen = overshoot_penalty(past, xy, d, has)
    pen.backward()
    assert float(pen.detach()) == pytest.approx((1.3 - REST_MARGIN_M) ** 2 / 3, rel=1e-5)
    assert float(past.grad[0, 0]) > 0 and float(past.grad[0, 1]) == 0.0   # descending it moves back, not sideways
    assert float(past.grad[1].abs().sum()) == 0.0


@pytest.mark.parametrize("plane", ["oncoming_lanes", "oncoming_lanes_net"])
def test_wrong_side_loss_needs_and_trains_the_oncoming_lanes_plane(pool, plane):
    from citra_train.conditions import ConditionConfig, make_conditions
    from citra_train.data import SceneBatch
    from citra_train.model import Core, ModelConfig
    from citra_train.render import CHANNELS, MapCache
    from citra_train.rollout import LossConfig, rollout
    cfg = ModelConfig(conv_channels=(4, 8, 8), embed=16, recurrent=16, latent=2, dec_hidden=16, film_hidden=8,
                      post_hidden=8, extra_channels=(plane,), in_channels=len(CHANNELS) + 1)
    maps = MapCache(pool.maps.root, channels=cfg.channels(CHANNELS))
    cand = pool.fixed(min(24, len(pool.index)))
    first = SceneBatch(cand, maps, T=6).render(0, SceneBatch(cand, maps, T=6).ego_gt()[:, 0])
    assert first.shape[1] == len(CHANNELS) + 1
    segs = [s for s, bv in zip(cand, first) if bv[-1].max() > 0.5][:3]
    assert segs, "no validation segment shows a lane running against its ego"
    rng = np.random.default_rng(0)
    conds = [make_conditions(s, ConditionConfig(strategy="sampled", p_c=1.0), rng) for s in segs]
    lc = LossConfig(oncoming_weight=1000.0)
    with pytest.raises(ValueError, match="oncoming_lanes"):
        rollout(small_core(), SceneBatch(segs, pool.maps, T=6), conds, "posterior", T=6, loss_cfg=lc)
    torch.manual_seed(0)
    core = Core(cfg)
    b = SceneBatch(segs, maps, T=6)
    r = rollout(core, b, conds, "posterior", T=6, loss_cfg=lc)
    assert torch.isfinite(r["oncoming"]) and float(r["oncoming"]) >= 0.0
    (r["nll_pos"] + 1000.0 * r["oncoming"]).backward()
    assert torch.isfinite(core.conv1.weight.grad).all() and core.conv1.weight.grad[:, -1].abs().sum() > 0


def test_box_means_are_pixel_means_for_every_channel_radius_and_point():
    """One box_means pass over several planes and radii (what a training
    step does) gives, for each, what one plane and one radius alone give,
    and the plain pixel mean where the box covers whole pixels."""
    from citra_train.rollout import box_means, integral_image
    g = torch.Generator().manual_seed(3)
    x = torch.rand(2, 3, 64, 64, generator=g)
    pts = torch.rand(2, 7, 2, generator=g) * 70 - 3               # some near or past the edges
    pts[:, 0] = torch.tensor([20.5, 30.5])                        # pixel centre: whole-pixel boxes
    radii = (1.5, 3.5, 7.5)
    m = box_means(integral_image(x), pts, radii)
    assert m.shape == (2, 3, 7, 3)
    for c in range(3):
        for k, r in enumerate(radii):
            alone = box_means(integral_image(x[:, c:c + 1]), pts, (r,))[:, 0, :, 0]
            assert torch.equal(m[:, c, :, k], alone)
            lo, hi = int(20.5 - r), int(20.5 + r)
            rlo, rhi = int(30.5 - r), int(30.5 + r)
            exact = x[:, c, rlo:rhi, lo:hi].mean((1, 2))
            assert torch.allclose(m[:, c, 0, k], exact, atol=1e-4), (c, r)



def test_standing_weight_changes_the_share_of_standing_egos(pool):
    standing = pool.set_sampling_weights(standing=0.01)["standing"]
    rng = np.random.default_rng(0)
    drawn = [float(s.states[s.ego_index, :40, 3].max()) < 0.5 for s in pool.sample(rng, 400)]
    assert standing > 0.05                       # the data has standing egos
    assert np.mean(drawn) < standing / 4         # and they are now rare in batches
    pool.set_sampling_weights()
    assert getattr(pool, "_p") is None


def _drives_toward_red(seg, horizon=30.0, lateral=1.8):
    """Independent re-check on a built segment: some frame of its first
    half where the ego moves and a same-way stop line ahead shows red."""
    ego = seg.states[seg.ego_index]
    for t in range(min(40, ego.shape[0]) // 2):
        x, y, h, v = ego[t]
        if not seg.mask[seg.ego_index, t] or v <= 2.0:
            continue
        for k, (lx, ly, lh) in enumerate(seg.light_pos):
            fwd = (lx - x) * np.cos(h) + (ly - y) * np.sin(h)
            lat = -(lx - x) * np.sin(h) + (ly - y) * np.cos(h)
            if 1 < fwd < horizon and abs(lat) < lateral and np.cos(lh - h) > np.cos(np.pi / 4) \
                    and seg.light_states[t, k] == 1:
                return True
    return False


def _check_oversampled(pool, flag, recheck, kind, n_plain=20):
    """`flag(j)` (the pool's own test) agrees with `recheck(segment)` (an
    independent one) on flagged and plain segments, and a weight of 20 for
    `kind` makes such segments at least 3x more common in samples."""
    flagged = [j for j in range(len(pool)) if flag(j)]
    assert flagged, f"the test pool has segments of kind {kind}"
    assert all(recheck(pool.get(j)) for j in flagged[:20])
    plain = [j for j in range(len(pool)) if j not in set(flagged)][:n_plain]
    assert not any(recheck(pool.get(j)) for j in plain)
    share = pool.set_sampling_weights(**{kind: 20.0})[kind]
    rng = np.random.default_rng(0)
    drawn = np.mean([recheck(s) for s in pool.sample(rng, 300)])
    assert drawn > 3 * share                     # oversampled
    pool.set_sampling_weights()
    assert getattr(pool, "_p") is None


def test_red_approach_weight_shows_more_braking_for_red(pool):
    _check_oversampled(pool, pool.approaches_red, _drives_toward_red, "red_approach")


def _drives_toward_standing(seg, horizon=25.0, lateral=1.8):
    """Independent re-check on a built segment: some frame of its first
    half where the ego moves and another agent heading the same way stands
    (< 0.5 m/s) ahead of it, within `lateral` m of its heading line."""
    ego = seg.states[seg.ego_index]
    for t in range(min(40, ego.shape[0]) // 2):
        x, y, h, v = ego[t]
        if not seg.mask[seg.ego_index, t] or v <= 2.0:
            continue
        for n in range(seg.states.shape[0]):
            if n == seg.ego_index or not seg.mask[n, t]:
                continue
            ox, oy, oh, ov = seg.states[n, t]
            fwd = (ox - x) * np.cos(h) + (oy - y) * np.sin(h)
            lat = -(ox - x) * np.sin(h) + (oy - y) * np.cos(h)
            if ov < 0.5 and 1 < fwd < horizon and abs(lat) < lateral and np.cos(oh - h) > np.cos(np.pi / 6):
                return True
    return False


@pytest.fixture(scope="module")
def train_pool(pool):
    """The training split of the quick set (its one validation shard has no queue)."""
    from citra_train.data import SegmentPool
    return SegmentPool("train", maps=pool.maps, log=lambda m: None)


def test_queue_approach_weight_shows_more_stopping_behind_a_standing_car(train_pool):
    _check_oversampled(train_pool, train_pool.approaches_queue, _drives_toward_standing, "queue_approach", n_plain=40)


def _turns(seg, min_turn=0.5):
    """Independent re-check on a built segment: the ego's heading at its last
    valid frame of the first 80 against its first, wrapped."""
    ok = np.nonzero(seg.mask[seg.ego_index, :80])[0]
    h = seg.states[seg.ego_index, ok, 2]
    return len(ok) > 1 and abs((h[-1] - h[0] + np.pi) % (2 * np.pi) - np.pi) > min_turn


def test_turn_weight_shows_more_turning_egos(train_pool):
    _check_oversampled(train_pool, train_pool.ego_turns, _turns, "turn", n_plain=40)


def _stops_unexplained(seg, T=80):
    """Independent re-check on a built segment: its ego moves faster than 2
    m/s, later slows below 0.3 m/s, and at that frame no red stop line lies
    within 8 m ahead of it and no agent heading its way (within 60 deg) within
    12 m ahead, both within 1.8 m of its heading line."""
    ego, ok = seg.states[seg.ego_index, :T], seg.mask[seg.ego_index, :T]
    fast = [t for t in range(len(ego)) if ok[t] and ego[t, 3] > 2.0]
    rest = [t for t in range(fast[0], len(ego)) if ok[t] and ego[t, 3] < 0.3] if fast else []
    if not rest:
        return False
    x, y, h, _ = ego[rest[0]]

    def ahead(px, py, ph, reach, same_way):
        fwd = (px - x) * np.cos(h) + (py - y) * np.sin(h)
        lat = -(px - x) * np.sin(h) + (py - y) * np.cos(h)
        return 1.0 < fwd < reach and abs(lat) < 1.8 and np.cos(ph - h) > np.cos(same_way)

    for (px, py, ph), state in zip(seg.light_pos, seg.light_states[rest[0]]):
        if state == 1 and ahead(px, py, ph, 8.0, np.pi / 4):
            return False
    for n in range(seg.states.shape[0]):
        if n != seg.ego_index and seg.mask[n, rest[0]] and ahead(*seg.states[n, rest[0], :3], 12.0, np.pi / 3):
            return False
    return True


def test_unexplained_stop_weight_shows_more_yielding_egos(train_pool):
    _check_oversampled(train_pool, train_pool.stops_unexplained, _stops_unexplained, "unexplained_stop", n_plain=40)


def test_a_supplement_gives_its_share_of_every_draw_and_renders(pool):
    """`SegmentPool.add_supplement`: the supplement's segments are drawn at
    its share whatever the two sizes, also under sampling weights, and name
    their maps by absolute path so the one MapCache renders them."""
    from citra_train.data import SceneBatch, SegmentPool
    mixed = SegmentPool("train", maps=pool.maps, log=lambda m: None)
    n_main = len(mixed)
    added = mixed.add_supplement(mixed.root, 0.25, log=lambda m: None)   # the same build as its own supplement
    assert added == n_main and len(mixed) == 2 * n_main
    for weights in ({}, {"queue_approach": 5.0}):
        if weights:
            mixed.set_sampling_weights(**weights)
        assert abs(mixed._p[mixed.source == 1].sum() - 0.25) < 1e-9
        segs = mixed.sample(np.random.default_rng(1), 800)
        share = np.mean([Path(s.map_path).is_absolute() for s in segs])
        assert abs(share - 0.25) < 0.05, share
    sup = [s for s in segs if Path(s.map_path).is_absolute()][:2]
    b = SceneBatch(sup, mixed.maps, T=4)
    bv = b.render(0, b.ego_gt()[:, 0])
    assert np.isfinite(bv).all() and bv.any()
    with pytest.raises(ValueError):
        mixed.add_supplement(mixed.root, 1.0)
