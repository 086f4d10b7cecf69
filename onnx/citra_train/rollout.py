"""Closed-loop rollouts of the ego (training and evaluation share this code).

At every step t the ego's birdview is rendered by libcitra from the ego's
*own predicted* state s^_t (others replayed from the data, the current
condition drawn / fed), the model gives a_t, the kinematics give s^_{t+1}.
In training z_t comes from the posterior q(z | a*_t, e_t, h_{t-1}) with
a*_t = inverse_kinematics(s^_t, s_{t+1}) (clamped to the limits): the action
that would take the predicted state to the next recorded one; the loss
compares s^_{t+1} with s_{t+1}. In evaluation z_t ~ N(0, I) (the prior, as
the runtime does).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from . import kinematics as K
from .conditions import ConditionTracker, EgoConditions
from .data import SceneBatch
from .render import CHANNELS, EGO_COL, EGO_ROW, METERS_PER_PIXEL

CH_OTHERS, CH_RED = CHANNELS.index("other_agents"), CHANNELS.index("light_red")
# the planes the auxiliary losses sample: drivable area, other agents, red lights
AUX_CHANNELS = [CHANNELS.index("drivable_area"), CH_OTHERS, CH_RED]


@dataclass
class LossConfig:
    sigma_pos: float = 0.5      # m
    sigma_heading: float = 0.1  # rad (loose: SUMO headings are lane tangents, not always the direction of motion)
    sigma_speed: float = 0.15   # m/s
    free_bits: float = 0.02     # nats per latent dimension per step
    lookahead: int = 10         # steps ahead of the 2nd posterior hint (0: none)
    posterior_inputs: str = "lookahead"  # "lookahead": q sees only the 1 s target; "full": also a*_t and the next state
    p_prior: float = 0.3        # fraction of segments rolled out with z from the prior (NLL only, no KL)
    # ego start perturbation (ChauffeurNet-style recovery), per segment
    detach_every: int = 1          # truncated BPTT through the kinematic chain: cut every k steps (0: never)
    p_perturb: float = 0.3
    perturb_lateral: float = 0.3   # m (std, clipped at 2.5 std)
    perturb_heading: float = 0.03  # rad (std)
    perturb_speed: float = 0.05    # relative (std)
    # auxiliary off-road loss (a documented deviation from the paper): the
    # predicted box's corners sampled on the (blurred) drivable-area channel
    # of the step's own birdview; 0 turns it off
    offroad_weight: float = 0.0
    # auxiliary collision and red-light losses (same deviation): points of the
    # ego's box sampled on the other-agents and the red-light channels of the
    # birdview rendered at the ego's own (detached) state, so frame and time
    # are exactly the renderer's; 0 turns each off
    collision_weight: float = 0.0
    redlight_weight: float = 0.0
    # auxiliary wrong-side loss (same deviation): the next box's corners
    # sampled on the model's oncoming_lanes or oncoming_lanes_net plane; 0: off
    oncoming_weight: float = 0.0
    # auxiliary overshoot loss (same deviation): where the recorded ego comes
    # to rest within the segment, the predicted box centre's progress past
    # that rest point (along the rest heading, beyond REST_MARGIN_M), squared;
    # 0: off. The model stops late (nose over red stop lines, 1-2.5 m short of
    # a queue's gap in SUMO) and the position likelihood, summed over every
    # step's error, hardly notices a metre there.
    rest_weight: float = 0.0


def perturb_start(s0: np.ndarray, rng, cfg: LossConfig) -> np.ndarray:
    s = s0.copy()
    for b in range(len(s)):
        if rng.random() < cfg.p_perturb:
            lat = float(np.clip(rng.normal(0, cfg.perturb_lateral), -2.5 * cfg.perturb_lateral, 2.5 * cfg.perturb_lateral))
            psi = s[b, 2]
            s[b, 0] += -np.sin(psi) * lat
            s[b, 1] += np.cos(psi) * lat
            s[b, 2] += float(np.clip(rng.normal(0, cfg.perturb_heading), -0.1, 0.1))
            s[b, 3] = max(0.0, s[b, 3] * (1.0 + float(np.clip(rng.normal(0, cfg.perturb_speed), -0.15, 0.15))))
    return s


def relative(s, target, scale):
    """target's position, heading and speed in the frame of state s, scaled: [B, 4]."""
    dx, dy = target[:, 0] - s[:, 0], target[:, 1] - s[:, 1]
    c, si = torch.cos(s[:, 2]), torch.sin(s[:, 2])
    fwd, left = c * dx + si * dy, -si * dx + c * dy
    return torch.stack([fwd / scale, left / (0.2 * scale), K.wrap_angle(target[:, 2] - s[:, 2]) / 0.3,
                        (target[:, 3] - s[:, 3]) / 3.0], 1).clamp(-5, 5)


# (forward, left) offsets of a box's points in units of (length, width)
CORNERS = ((0.5, 0.5), (0.5, -0.5), (-0.5, -0.5), (-0.5, 0.5))
BOX_POINTS = CORNERS + ((0.5, 0.0), (0.0, 0.5), (-0.5, 0.0), (0.0, -0.5), (0.0, 0.0))
FRONT_POINTS = ((0.5, 0.5), (0.5, 0.0), (0.5, -0.5))


def box_corners_px(s_prev, s_next, length, width, mpp=METERS_PER_PIXEL, ego_col=EGO_COL, ego_row=EGO_ROW,
                   offsets=CORNERS):
    """Corners [B, 4, 2] (or the points `offsets` [B, P, 2]) of the box at
    s_next as continuous (col, row) image coordinates of the birdview
    rendered at s_prev (the renderer's frame: col = ego_col - left / mpp,
    row = ego_row - forward / mpp, see src/render/birdview.rs).
    Differentiable in s_next. All points in one set of tensor operations
    (a loop over them cost more than the model's forward pass)."""
    dx, dy = s_next[:, 0] - s_prev[:, 0], s_next[:, 1] - s_prev[:, 1]
    c0, s0 = torch.cos(s_prev[:, 2]), torch.sin(s_prev[:, 2])
    fwd, left = (c0 * dx + s0 * dy)[:, None], (-s0 * dx + c0 * dy)[:, None]
    rel = s_next[:, 2] - s_prev[:, 2]
    cr, sr = torch.cos(rel)[:, None], torch.sin(rel)[:, None]
    off = torch.as_tensor(offsets, dtype=s_next.dtype, device=s_next.device)     # [P, 2]
    cf, cl = off[:, 0] * length[:, None], off[:, 1] * width[:, None]             # [B, P]
    f = fwd + cf * cr - cl * sr
    l = left + cf * sr + cl * cr
    return torch.stack([ego_col - l / mpp, ego_row - f / mpp], -1)


def integral_image(channels):
    """[B, C, H, W] -> [B, C, H+1, W+1] with S[..., i, j] = sum x[..., :i, :j]."""
    import torch.nn.functional as F
    return F.pad(channels.cumsum(-1).cumsum(-2), (1, 0, 1, 0))


def box_means(S, points_px, radii):
    """Means of every channel of the integral image `S` [B, C, H+1, W+1]
    over square boxes of half-size r pixels (each r in `radii`) around
    continuous (col, row) points [B, P, 2]: [B, C, P, R]. S is sampled
    bilinearly at the boxes' corners (cost per point, not per pixel: a
    full-image blur cost as much as the rest of the step), all points,
    radii and corners in one grid_sample."""
    import torch.nn.functional as F
    B, _, H1, W1 = S.shape
    H, W = H1 - 1, W1 - 1
    r = torch.as_tensor(radii, dtype=points_px.dtype, device=points_px.device)
    u, v = points_px[..., 0, None], points_px[..., 1, None]                   # [B, P, 1]
    u1, u2 = (u - r).clamp(0, W), (u + r).clamp(0, W)                         # [B, P, R]
    v1, v2 = (v - r).clamp(0, H), (v + r).clamp(0, H)
    uu, vv = torch.stack([u2, u1, u2, u1], -1), torch.stack([v2, v2, v1, v1], -1)   # [B, P, R, 4]
    grid = torch.stack([uu / W * 2 - 1, vv / H * 2 - 1], -1).reshape(B, -1, 1, 2).to(S.dtype)
    g = F.grid_sample(S, grid, align_corners=True, padding_mode="border")[..., 0]
    g = g.reshape(B, S.shape[1], *uu.shape[1:])                                # [B, C, P, R, 4]
    total = g[..., 0] - g[..., 1] - g[..., 2] + g[..., 3]
    return total / ((u2 - u1) * (v2 - v1)).clamp(min=1e-3)[:, None]


# The box radii (pixels) each penalty averages over, and all of them for
# the one sampling pass of a training step (rollout()).
OFFROAD_RADII, NEAR_RADII = (3.5, 7.5), (1.5, 3.5)
ALL_RADII = (1.5, 3.5, 7.5)


def offroad_from_means(m):
    """Off-road penalty from the drivable-area means [B, P, 2] over OFFROAD_RADII."""
    d = 0.5 * (m[..., 0] + m[..., 1])
    return (torch.relu(0.5 - d) ** 2).sum(1).mean()


def collision_from_means(m):
    """Collision penalty from the other-agents means [B, P, 2] over NEAR_RADII."""
    d = (m[..., 0] + m[..., 1]) / 2
    return (d ** 2).sum(1).mean()


def redlight_from_means(m):
    """Red-light penalty from the red-light means [B, P, 2] over NEAR_RADII."""
    d = (m[..., 0] + m[..., 1]) / 2
    return d.sum(1).mean()


def offroad_penalty(drivable, corners_px):
    """Mean over boxes of sum over corners of relu(0.5 - d)^2, d the mean of
    the drivable-area channel [B, H, W] over a 7x7 and a 15x15 pixel box
    around each corner (averaged), so d = 0.5 on the road's edge and the
    gradient reaches ~4 m beyond it."""
    return offroad_from_means(box_means(integral_image(drivable[:, None]), corners_px, OFFROAD_RADII)[:, 0])


def collision_penalty(others, points_px):
    """Mean over boxes of sum over the box's points of d^2, d the mean of
    the other-agents channel over 3x3 and 7x7 pixels (1.8 and 4.2 m) around each
    point, averaged (a tent-like kernel: no flat top): zero while every point
    is more than ~2 m from any other box (a queue keeps 2.5 m), growing as
    the box overlaps one."""
    return collision_from_means(box_means(integral_image(others[:, None]), points_px, NEAR_RADII)[:, 0])


def oncoming_from_means(m):
    """Wrong-side penalty from the oncoming-lanes means [B, 4] (each corner's 3x3 pixels, 1.8 m): sum over
    corners of d^2, zero while the box keeps ~1 m off every lane running against it (a car centred in its
    lane keeps ~0.85 m), growing as it enters one."""
    return (m ** 2).sum(1).mean()


def oncoming_penalty(oncoming, corners_px):
    """oncoming_from_means of the oncoming_lanes plane [B, H, W] at the box corners [B, 4, 2] (pixels)."""
    return oncoming_from_means(box_means(integral_image(oncoming[:, None]), corners_px, NEAR_RADII[:1])[:, 0, :, 0])


def redlight_penalty(red, front_px):
    """Mean over boxes of sum over the box's front points of d, d the mean of
    the red-light channel (1 m thick stop lines) over 3x3 and 7x7 pixels
    around each point, averaged (a box filter alone is flat while the line
    lies inside it): a push back from a red stop line felt within ~2 m of it."""
    return redlight_from_means(box_means(integral_image(red[:, None]), front_px, NEAR_RADII)[:, 0])


REST_SPEED = 0.3       # m/s: the recorded ego is at rest below this speed
REST_MIN_FRAMES = 5    # ... for at least this many frames at the segment's end
REST_MARGIN_M = 0.3    # progress past the rest point that costs nothing


def rest_points(gt):
    """Where each recorded ego [B, T, 4] comes to rest for good: (point [B, 2],
    unit heading [B, 2], has_rest [B] bool). has_rest: the ego's last
    REST_MIN_FRAMES frames (at least) are below REST_SPEED; the point is the
    first frame of that final rest (frame 0 for an ego that stands throughout)."""
    slow = gt[..., 3] < REST_SPEED                                   # [B, T]
    T = gt.shape[1]
    moving_after = np.where(~slow, np.arange(T)[None], -1).max(1)    # last frame above REST_SPEED (-1: none)
    first_rest = moving_after + 1
    has = (T - first_rest) >= REST_MIN_FRAMES
    idx = np.minimum(first_rest, T - 1)
    at = gt[np.arange(len(gt)), idx]
    return at[:, :2], np.stack([np.cos(at[:, 2]), np.sin(at[:, 2])], 1), has


def overshoot_penalty(s, rest_xy, rest_dir, has_rest):
    """Mean over the batch of relu(progress of s [B, 4] past the rest point -
    REST_MARGIN_M)^2, zero for egos whose recording does not come to rest."""
    over = ((s[:, :2] - rest_xy) * rest_dir).sum(1) - REST_MARGIN_M
    return (torch.relu(over) ** 2 * has_rest).mean()


def kl_std_normal(mu, logstd):
    return 0.5 * (mu ** 2 + torch.exp(2 * logstd) - 1.0) - logstd


def rollout(core, batch: SceneBatch, conds: list[EgoConditions], mode: str = "posterior",
            T: int | None = None, start=None, loss_cfg: LossConfig | None = None, gen=None,
            record_bv_stats=False, prior_mask=None, device="cpu"):
    """Rolls the egos of `batch` out for T-1 steps.

    mode "posterior": returns a dict of loss terms (torch scalars, mean over
    batch and steps) plus diagnostics; mode "prior": no gradients, returns the
    predicted tracks. Both return "pred" [B, T, 4] (numpy) and condition stats.
    """
    cfg = core.cfg
    T = T or batch.T
    B = len(batch.segs)
    gt_np = batch.ego_gt()[:, :T]
    dev = torch.device(device)
    gt = torch.as_tensor(gt_np, dtype=torch.float32, device=dev)
    lr = torch.as_tensor(batch.lr(), dtype=torch.float32, device=dev)
    s0 = gt_np[:, 0] if start is None else start
    s = torch.as_tensor(s0, dtype=torch.float32, device=dev)
    h = torch.zeros(B, cfg.recurrent, device=dev)
    tracker = ConditionTracker(conds)
    for b in range(B):
        batch.set_waypoint(b, tracker.waypoint(b))
    post = mode == "posterior"
    lc = loss_cfg or LossConfig()
    prior_rows = torch.zeros(B, dtype=torch.bool)
    if post and prior_mask is not None:
        prior_rows = torch.as_tensor(prior_mask, dtype=torch.bool, device=dev)
    pred = [s.detach().cpu().numpy().astype(np.float64)]
    nll_pos, nll_head, nll_speed, kls, offroad_pen, coll_pen, red_pen, onc_pen = [], [], [], [], [], [], [], []
    interact = post and (lc.collision_weight > 0 or lc.redlight_weight > 0)
    aux_channels = list(AUX_CHANNELS)
    if post and lc.oncoming_weight > 0:
        names = cfg.channels(CHANNELS)
        seen = [n for n in ("oncoming_lanes", "oncoming_lanes_net") if n in names]
        if not seen:
            raise ValueError("the wrong-side loss samples an oncoming_lanes plane, which this model does not see")
        aux_channels.append(names.index(seen[0]))
    if post and (lc.offroad_weight > 0 or interact or lc.oncoming_weight > 0):
        dims = torch.as_tensor(batch.ego_dims(), dtype=torch.float32, device=dev)   # [B, 2] length, width
    if post and lc.rest_weight > 0:
        rest_xy, rest_dir, has_rest = (torch.as_tensor(a, dtype=torch.float32, device=dev) for a in rest_points(gt_np))
    rest_pen = []
    collide = np.zeros(B, dtype=bool)
    offroad = np.zeros(B, dtype=bool)
    grad_ctx = torch.enable_grad() if post else torch.no_grad()
    with grad_ctx:
        for t in range(T - 1):
            bv_np = batch.render(t, pred[-1])
            if record_bv_stats:
                ego = bv_np[:, 4]
                collide |= (ego * bv_np[:, 2]).sum((1, 2)) > 2.0
                offroad |= (ego * (1.0 - bv_np[:, 0])).sum((1, 2)) > 4.0
            bv = torch.from_numpy(bv_np).to(dev)       # a fresh array per step (SceneBatch.render)
            s_rendered = s                             # the (undetached) state bv was rendered at
            ts_np, m_np = tracker.target_speed()
            ts = torch.from_numpy(ts_np)[:, None].to(dev)
            m = torch.from_numpy(m_np)[:, None].to(dev)
            speed = s[:, 3:4]
            if post:
                a_star = K.inverse(s.detach(), gt[:, t + 1], lr)
                a_star = torch.stack([a_star[:, 0].clamp(-cfg.max_deceleration, cfg.max_acceleration),
                                      a_star[:, 1].clamp(-cfg.max_steering, cfg.max_steering)], 1)
                far = relative(s.detach(), gt[:, min(t + lc.lookahead, T - 1)], lc.lookahead) if lc.lookahead else torch.zeros(B, 4, device=dev)
                hint = torch.cat([relative(s.detach(), gt[:, t + 1], 2.0), far], 1)
                if lc.posterior_inputs == "lookahead":
                    # q(z | 1 s target, e_t, h_{t-1}): z carries intent, not this step's action
                    hint = torch.cat([torch.zeros(B, 4, device=dev), far], 1)
                    a_star = torch.zeros_like(a_star)
                eps = torch.randn(B, cfg.latent).to(dev)
                if prior_rows.any():
                    # z = eps (a prior sample) on prior rows: mu = 0, std = 1 there
                    a, h, (mu, logstd) = core.step(bv, h, speed, ts, m, a_star=a_star, hint=hint, noise=eps,
                                                   prior_rows=prior_rows)
                else:
                    a, h, (mu, logstd) = core.step(bv, h, speed, ts, m, a_star=a_star, hint=hint, noise=eps)
                kls.append(kl_std_normal(mu, logstd)[~prior_rows] if prior_rows.any() else kl_std_normal(mu, logstd))
            else:
                z = torch.randn(B, cfg.latent, generator=gen).to(dev)
                a, h, _ = core.step(bv, h, speed, ts, m, z=z)
            s_in = s.detach() if (post and lc.detach_every and (t + 1) % lc.detach_every == 0) else s
            s = K.step(s_in, a.float(), lr, K.DT, cfg.max_speed, wrap=False)   # kinematics in fp32 under bf16 autocast
            if post and (lc.offroad_weight > 0 or interact or lc.oncoming_weight > 0):
                # The auxiliary losses, sampled on bv in one pass: the next box's
                # corners on the drivable area (differentiable in s^_{t+1}); and
                # from t = 1 on, as bv was rendered at s^_t with the others at
                # frame t, the current box's points (the ego's own pixels,
                # differentiable in s^_t) on the other-agents and red-light planes.
                frame = s_rendered.detach()
                corners = box_corners_px(frame, s, dims[:, 0], dims[:, 1])
                box = box_corners_px(frame, s_rendered, dims[:, 0], dims[:, 1], offsets=BOX_POINTS + FRONT_POINTS)
                S = integral_image(bv[:, aux_channels].float())
                means = box_means(S, torch.cat([corners, box], 1), ALL_RADII)      # [B, 3 (4), 4 + 9 + 3, 3]
                n_box = len(BOX_POINTS)
                if lc.offroad_weight > 0:
                    offroad_pen.append(offroad_from_means(means[:, 0, :4, 1:]))
                if lc.oncoming_weight > 0:
                    onc_pen.append(oncoming_from_means(means[:, 3, :4, 0]))
                if interact and t > 0:
                    if lc.collision_weight > 0:
                        coll_pen.append(collision_from_means(means[:, 1, 4:4 + n_box, :2]))
                    if lc.redlight_weight > 0:
                        red_pen.append(redlight_from_means(means[:, 2, 4 + n_box:, :2]))
            if post and lc.rest_weight > 0:
                rest_pen.append(overshoot_penalty(s, rest_xy, rest_dir, has_rest))
            if post:
                d = s - gt[:, t + 1]
                nll_pos.append(0.5 * (d[:, 0] ** 2 + d[:, 1] ** 2) / lc.sigma_pos ** 2)
                nll_head.append(0.5 * (K.wrap_angle(d[:, 2]) / lc.sigma_heading) ** 2)
                nll_speed.append(0.5 * (d[:, 3] / lc.sigma_speed) ** 2)
            s_np = s.detach().cpu().numpy().astype(np.float64)
            changed = tracker.update(s_np)
            for b in np.nonzero(changed)[0]:
                batch.set_waypoint(int(b), tracker.waypoint(int(b)))
            pred.append(s_np)
    pred = np.stack(pred, 1)
    out = {"pred": pred, "gt": gt_np, "w_reached": tracker.w_reached.copy(), "ts_reached": tracker.ts_reached.copy(),
           "kw": tracker.kw.copy(), "kts": tracker.kts.copy(), "collide": collide, "offroad": offroad}
    if post:
        kl = torch.stack(kls, 0)                       # [T-1, B_q, Z]
        kl_dim = kl.mean((0, 1)) if kl.shape[1] else torch.zeros(cfg.latent, device=dev)
        out.update({
            "nll_pos": torch.stack(nll_pos).mean(), "nll_heading": torch.stack(nll_head).mean(),
            "nll_speed": torch.stack(nll_speed).mean(),
            "kl": kl_dim.sum(), "kl_fb": torch.clamp(kl_dim, min=lc.free_bits).sum(),
            "offroad": torch.stack(offroad_pen).mean() if offroad_pen else torch.zeros((), device=dev),
            "collision": torch.stack(coll_pen).mean() if coll_pen else torch.zeros((), device=dev),
            "redlight": torch.stack(red_pen).mean() if red_pen else torch.zeros((), device=dev),
            "oncoming": torch.stack(onc_pen).mean() if onc_pen else torch.zeros((), device=dev),
            "overshoot": torch.stack(rest_pen).mean() if rest_pen else torch.zeros((), device=dev),
        })
    return out


def displacement(pred, gt):
    """Per-step ego position error [B, T]."""
    return np.linalg.norm(pred[..., :2] - gt[..., :2], axis=-1)
