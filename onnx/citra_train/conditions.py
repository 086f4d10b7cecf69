"""Training conditions (Control-ITRA, Algorithms 1-3) and their reach rules.

- Algorithm 2 (waypoints sampled in space): from t_target (segment start)
  draw d_r ~ U(d_min, d_max), take the farthest t_c >= t_target whose
  position is within d_r of s_{t_target} *without leaving that disc in
  between* (for tracks that do not come back this is the paper's "maximum
  t_c"; for loops it keeps the waypoints in travel order), add s_{t_c},
  continue from t_c, until N conditions or the end of the (clean) track.
- Algorithm 3 (target speeds sampled in time): t_c = min(t_target + dt_r, T_max),
  dt_r ~ U{dt_min..dt_max} steps; add v_{t_c}; continue from t_c.
- Cruise target speeds (`p_ts_cruise`, a documented deviation from the
  paper): a share of target-speed segments get one target speed, the ego's
  top recorded speed (over its clean track, or the segment's own frames, or
  those only for segments that slow after it, or those only where that
  slowing has a visible cause: `ts_cruise_over`), which the recording does
  not hold (it stops at a red light, queues, turns slowly).
- "Last timestep": one waypoint = the ego's position at the segment's last
  frame, one target speed = its speed there.
- Reach and what follows, the runtime's rules (src/scene/mod.rs,
  `advance_conditions`; cross-checked against the library in
  onnx/tests/test_train_conditions.py): a waypoint is reached within
  R = 2.0 m of the box centre, and after a step every waypoint reached in a
  row is passed (several in one step if they lie close together); past the
  last waypoint none is drawn. A target speed is reached within
  eps_v = 1.0 m/s; the training host then sets the next one of the list,
  and the LAST target speed holds (mask stays 1) for the rest of the
  rollout, as a target set through citra_scene_set_target_speed holds until
  the host clears it. The current condition is shown (drawn / fed) at
  step t; after the step the new state is checked (the runtime's order).
- Switches (Algorithm 1's p_C, split by type): with probability p_c the
  segment is conditioned; a conditioned segment gets W only, TS only or
  both with probabilities `mix` (default 1/3 each), so the model sees none,
  W, TS and W/TS (p_c = 0.75 gives 25% each).

The ego's track beyond the segment (`seg.ego_track_states`) is used up to
its first flagged row or frame gap after the segment start.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from citra import contract

# The runtime's reach rules (citra_contract_json).
WAYPOINT_RADIUS = contract()["waypoint_radius"]
SPEED_EPS = contract()["target_speed_tolerance"]


@dataclass
class ConditionConfig:
    strategy: str = "sampled"       # "none" (ITRA), "last" (last timestep), "sampled" (Control-ITRA)
    p_c: float = 0.75
    mix: tuple = (1 / 3, 1 / 3, 1 / 3)   # W only, TS only, W and TS (given conditioned)
    d_min: float = 5.0              # m
    d_max: float = 30.0             # m
    n_w: int = 10
    dt_min: int = 10                # steps (1 s)
    dt_max: int = 40                # steps (4 s)
    n_ts: int = 10
    radius: float = WAYPOINT_RADIUS
    speed_eps: float = SPEED_EPS
    # lateral jitter of training waypoints (std, m; clipped at 1.5 m so the
    # recorded track still passes within the 2 m radius): hosts place
    # waypoints up to ~1.5 m off the lane centre, SUMO's data never does
    waypoint_jitter: float = 0.0
    # share of target-speed segments given ONE "cruise" target speed instead
    # of Algorithm 3's list: the ego's top speed over its clean track (the
    # segment and beyond). Algorithm 3 samples the recorded future speed, so a
    # car that stopped at a red light or behind a queue was always told to
    # stop; a host's target speed (8 m/s in the towns, a lane's speed limit in
    # SUMO) is a desired speed, and the model learned to obey it over lights
    # and leaders (onnx/eval/diagnosis/README.md). Cruise targets show
    # it a target it must not reach where the road ahead is red or queued.
    p_ts_cruise: float = 0.0
    # over which frames the cruise target's top speed is taken: "track" (the
    # segment and the recording beyond it; A/B 14: often a speed the segment
    # never reaches, and target-speed reach fell 0.985 -> 0.846) or "segment"
    # (the segment's own frames: the recording reaches it at least once, and
    # may still slow or stop after it; A/B 15: reach fell too, to 0.934) or
    # "slowing" (as "segment", only for segments whose recording slows after
    # its top speed; Algorithm 3 stays for the others)
    ts_cruise_over: str = "track"


def clean_future_track(seg) -> np.ndarray:
    """The ego's states from the segment's first frame on, [K, 4], cut at the
    first flagged row or frame gap."""
    fr = np.asarray(seg.ego_track_frames)
    st = np.asarray(seg.ego_track_states, dtype=np.float64)
    flags = np.asarray(seg.ego_track_flags)
    i0 = int(np.searchsorted(fr, seg.frames[0]))
    fr, st, flags = fr[i0:], st[i0:], flags[i0:]
    bad = np.nonzero((flags != 0) | np.r_[False, np.diff(fr) != 1])[0]
    end = int(bad[0]) if len(bad) else len(fr)
    end = max(end, 1)
    return st[:end]


def sample_waypoints(xy: np.ndarray, rng: np.random.Generator, d_min: float, d_max: float, n_max: int) -> np.ndarray:
    """Algorithm 2 on positions xy [K, 2]: an ordered list of waypoints [M, 2]."""
    xy = np.asarray(xy, dtype=np.float64)
    K = len(xy)
    out = []
    t = 0
    while True:
        d_r = rng.uniform(d_min, d_max)
        dist = np.linalg.norm(xy[t:] - xy[t], axis=1)
        outside = np.nonzero(dist > d_r)[0]
        tc = t + (int(outside[0]) - 1 if len(outside) else K - 1 - t)
        if tc <= t:               # the very next sample is already farther than d_r
            tc = min(t + 1, K - 1)
        out.append(xy[tc])
        t = tc
        if not (len(out) < n_max and t < K - 1):
            break
    return np.array(out).reshape(-1, 2)


def sample_target_speeds(v: np.ndarray, rng: np.random.Generator, dt_min: int, dt_max: int, n_max: int) -> np.ndarray:
    """Algorithm 3 on speeds v [K]: an ordered list of target speeds [M]."""
    v = np.asarray(v, dtype=np.float64)
    K = len(v)
    out = []
    t = 0
    while True:
        dt_r = int(rng.integers(dt_min, dt_max + 1))
        tc = min(t + dt_r, K - 1)
        out.append(v[tc])
        t = tc
        if not (len(out) < n_max and t < K - 1):
            break
    return np.array(out)


def jitter_waypoints(wps, track, rng, std, clip=1.5):
    """Moves each waypoint sideways (normal to the track's heading at its
    nearest track point) by N(0, std) clipped at +-clip metres."""
    out = wps.copy()
    for k, w in enumerate(wps):
        i = int(np.argmin(np.linalg.norm(track[:, :2] - w, axis=1)))
        psi = track[i, 2]
        off = float(np.clip(rng.normal(0.0, std), -clip, clip))
        out[k] += off * np.array([-np.sin(psi), np.cos(psi)])
    return out


@dataclass
class EgoConditions:
    waypoints: np.ndarray      # [M, 2] (M may be 0)
    speeds: np.ndarray         # [M']

    @property
    def kind(self) -> str:
        w, s = len(self.waypoints) > 0, len(self.speeds) > 0
        return {(False, False): "-", (True, False): "W", (False, True): "TS", (True, True): "W/TS"}[(w, s)]


def last_timestep_conditions(seg, use_w=True, use_ts=True) -> EgoConditions:
    last = seg.states[seg.ego_index, -1]
    return EgoConditions(np.array([last[:2]]) if use_w else np.zeros((0, 2)),
                         np.array([last[3]]) if use_ts else np.zeros(0))


def draw_switches(cfg: ConditionConfig, rng: np.random.Generator):
    """(use_w, use_ts) for one segment."""
    if cfg.strategy == "none" or rng.random() >= cfg.p_c:
        return False, False
    k = rng.choice(3, p=np.asarray(cfg.mix) / np.sum(cfg.mix))
    return (k in (0, 2)), (k in (1, 2))


def make_conditions(seg, cfg: ConditionConfig, rng: np.random.Generator) -> EgoConditions:
    use_w, use_ts = draw_switches(cfg, rng)
    if cfg.strategy == "none" or not (use_w or use_ts):
        return EgoConditions(np.zeros((0, 2)), np.zeros(0))
    if cfg.strategy == "last":
        return last_timestep_conditions(seg, use_w, use_ts)
    if cfg.strategy != "sampled":
        raise ValueError(f"unknown condition strategy {cfg.strategy!r}")
    track = clean_future_track(seg)
    wps = sample_waypoints(track[:, :2], rng, cfg.d_min, cfg.d_max, cfg.n_w) if use_w else np.zeros((0, 2))
    if len(wps) and cfg.waypoint_jitter > 0:
        wps = jitter_waypoints(wps, track, rng, cfg.waypoint_jitter)
    if not use_ts:
        tss = np.zeros(0)
    elif cfg.p_ts_cruise > 0 and cruise_applies(track, seg.states.shape[1], cfg.ts_cruise_over) \
            and (cfg.ts_cruise_over != "explained" or slowing_explained(seg)) and rng.random() < cfg.p_ts_cruise:
        tss = cruise_target_speed(track, None if cfg.ts_cruise_over == "track" else seg.states.shape[1])
    else:
        tss = sample_target_speeds(track[:, 3], rng, cfg.dt_min, cfg.dt_max, cfg.n_ts)
    return EgoConditions(wps, tss)


SLOWING_MPS = 2.0    # "slowing": the recording falls this far below its top speed after reaching it


def cruise_applies(track: np.ndarray, frames: int, over: str) -> bool:
    """Whether a cruise target may replace Algorithm 3's list: always for
    "track" and "segment"; for "slowing" only where the recording, within
    the segment's frames, slows by more than SLOWING_MPS after its top speed
    (a light, a leader, a turn, a give-way: where Algorithm 3 would tell the
    model to slow, a cruise target shows it slowing for what it sees)."""
    if over in ("track", "segment"):
        return True
    if over not in ("slowing", "explained"):
        raise ValueError(f"unknown cruise target span {over!r}")
    v = track[:frames, 3]
    top = int(np.argmax(v))
    return bool(np.min(v[top:]) < v[top] - SLOWING_MPS)


def ahead_in_lane(x, y, h, px, py, ph, reach, lateral, same_way):
    """Whether points (px, py) heading ph lie 1-`reach` m ahead of an ego at
    (x, y) heading h, within `lateral` m of its heading line, and point its
    way (headings within `same_way` rad). Broadcasts: ego arrays [F, 1]
    against points [L] (or [F, N]) give [F, L]. The one test of "ahead in
    the ego's lane" for the sampling weights (`SegmentPool.approaches_red`,
    `approaches_queue`) and the explained cruise targets."""
    dx, dy = px - x, py - y
    fwd = dx * np.cos(h) + dy * np.sin(h)
    lat = -dx * np.sin(h) + dy * np.cos(h)
    return (fwd > 1.0) & (fwd < reach) & (np.abs(lat) < lateral) & (np.cos(ph - h) > np.cos(same_way))


# What the ego can see that explains its slowing ("explained" cruise targets).
STOP_LINE_AHEAD_M = 40.0   # a red or yellow stop line of the ego's way this far ahead
LEADER_AHEAD_M = 30.0      # a slower car in the ego's lane this far ahead
LANE_HALF_WIDTH_M = 1.8
TURN_RAD = np.radians(25)  # the ego turns this much while slowing


def slowing_explained(seg) -> bool:
    """Whether the ego's slowing in the segment (from its top speed to its
    lowest speed after it) has a cause the model can see: a red or yellow
    stop line of its way ahead, a slower or standing car ahead in its lane,
    or a turn. An unexplained slowing (a give-way with nothing in sight, a
    driver's dawdling) under a cruise target would teach the model that a
    target speed is a loose ceiling, and it then drives below targets where
    the road is clear (the line lost waypoint and target-speed reach so)."""
    e = seg.ego_index
    ok = seg.mask[e]
    v = np.where(ok, seg.states[e, :, 3], -np.inf)
    top = int(np.argmax(v))
    low = top + int(np.argmin(np.where(ok[top:], seg.states[e, top:, 3], np.inf)))
    span = np.arange(top, low + 1)
    span = span[ok[span]]
    ego = seg.states[e, span]                                   # [F, 4]
    x, y, h = ego[:, 0:1], ego[:, 1:2], ego[:, 2:3]

    def ahead(px, py, ph, reach, same_way):
        return ahead_in_lane(x, y, h, px, py, ph, reach, LANE_HALF_WIDTH_M, same_way)

    dh = np.angle(np.exp(1j * (ego[-1, 2] - ego[0, 2])))
    if abs(dh) > TURN_RAD:
        return True
    lp = np.asarray(seg.light_pos).reshape(-1, 3)
    if len(lp):
        stop = np.isin(seg.light_states[span], (1, 2))          # red, yellow: [F, L]
        if np.any(ahead(lp[:, 0], lp[:, 1], lp[:, 2], STOP_LINE_AHEAD_M, np.pi / 4) & stop):
            return True
    others = [n for n in range(len(seg.states)) if n != e]
    if others:
        o = seg.states[others][:, span]                          # [N, F, 4]
        om = seg.mask[others][:, span]
        near = ahead(o[..., 0].T, o[..., 1].T, o[..., 2].T, LEADER_AHEAD_M, np.pi / 6)   # [F, N]
        slower = (o[..., 3].T < ego[:, 3:4] - 0.5) | (o[..., 3].T < 0.5)
        if np.any(near & slower & om.T):
            return True
    return False


def cruise_target_speed(track: np.ndarray, frames: int | None = None) -> np.ndarray:
    """One target speed: the top recorded speed of the ego's clean track
    [K, 4] (from the segment's start), over its first `frames` frames (None:
    to the end of the recording)."""
    return np.array([float(np.max(track[:frames, 3]))])


class ConditionTracker:
    """Per-batch condition state during a rollout (Algorithm 1's index k)."""

    def __init__(self, conds: list[EgoConditions], radius=WAYPOINT_RADIUS, speed_eps=SPEED_EPS):
        self.conds = conds
        self.kw = np.zeros(len(conds), dtype=np.int64)
        self.kts = np.zeros(len(conds), dtype=np.int64)
        self.radius, self.eps = radius, speed_eps
        self.w_reached = np.zeros(len(conds), dtype=np.int64)
        self.ts_reached = np.zeros(len(conds), dtype=np.int64)

    def waypoint(self, b):
        c = self.conds[b]
        return c.waypoints[self.kw[b]] if self.kw[b] < len(c.waypoints) else None

    def target_speed(self):
        """The target speed shown at this step and its mask: the current one
        of the list, or the last one once all were reached (it holds)."""
        ts = np.zeros(len(self.conds), dtype=np.float32)
        m = np.zeros(len(self.conds), dtype=np.float32)
        for b, c in enumerate(self.conds):
            if len(c.speeds):
                ts[b], m[b] = c.speeds[min(self.kts[b], len(c.speeds) - 1)], 1.0
        return ts, m

    def update(self, states: np.ndarray) -> np.ndarray:
        """After a step: advance conditions reached by `states` [B, 4].
        Returns a bool [B]: the shown waypoint changed."""
        changed = np.zeros(len(self.conds), dtype=bool)
        for b, c in enumerate(self.conds):
            w = self.waypoint(b)
            while w is not None and np.hypot(states[b, 0] - w[0], states[b, 1] - w[1]) <= self.radius:
                self.kw[b] += 1
                self.w_reached[b] += 1
                changed[b] = True
                w = self.waypoint(b)
            if self.kts[b] < len(c.speeds) and abs(states[b, 3] - c.speeds[self.kts[b]]) <= self.eps:
                self.kts[b] += 1
                self.ts_reached[b] += 1
        return changed
