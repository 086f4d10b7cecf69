"""In-memory representation of one recorded/simulated run at 10 Hz, quality
flags (jumps, gaps/teleports, collisions) and segment cutting."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .conventions import DT, wrap_angle

FLAG_JUMP = 1        # position or heading jump between consecutive frames
FLAG_COLLISION = 2   # within a window around a reported collision
FLAG_GAP = 4         # frame(s) missing before this one (teleport / vanish)


@dataclass
class RunTracks:
    """All tracks of one run. Rows are sorted by (agent, frame)."""
    num_frames: int
    agent_ids: np.ndarray          # [A] str
    agent_class: np.ndarray        # [A] int8
    agent_length: np.ndarray       # [A] float32
    agent_width: np.ndarray        # [A] float32
    agent_lr: np.ndarray           # [A] float32
    track_offsets: np.ndarray      # [A+1] int64
    track_frame: np.ndarray        # [R] int32
    track_xy: np.ndarray           # [R, 2] float64
    track_heading: np.ndarray      # [R] float32
    track_speed: np.ndarray        # [R] float32
    track_flag: np.ndarray = None  # [R] uint8
    light_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="<U1"))
    light_states: np.ndarray = None  # [num_frames, L] int8
    light_pos: np.ndarray = None     # [L, 3] float32 (x, y, heading of stop line)
    dt: float = DT
    time0: float = 0.0               # time of frame 0 in the source (s)
    never_ego: np.ndarray = None     # [A] bool: agents no segment takes as its ego (cars told to halt in a lane)

    def __post_init__(self):
        if self.track_flag is None:
            self.track_flag = np.zeros(len(self.track_frame), dtype=np.uint8)
        if self.never_ego is None:
            self.never_ego = np.zeros(len(self.agent_ids), dtype=bool)
        if self.light_states is None:
            self.light_states = np.zeros((self.num_frames, len(self.light_ids)), dtype=np.int8)
        if self.light_pos is None:
            self.light_pos = np.zeros((len(self.light_ids), 3), dtype=np.float32)

    @property
    def num_agents(self) -> int:
        return len(self.agent_ids)

    def agent_of_row(self) -> np.ndarray:
        return np.repeat(np.arange(self.num_agents, dtype=np.int32), np.diff(self.track_offsets))


def build_run(agent_key, frame, x, y, heading, speed, agent_info, num_frames=None, **kw) -> RunTracks:
    """Build RunTracks from per-row arrays.

    agent_key: [R] hashable id per row; agent_info: dict id -> (class, length, width, lr).
    Rows of one agent at the same frame are de-duplicated (first kept).
    """
    agent_key = np.asarray(agent_key).astype(str)
    frame = np.asarray(frame, dtype=np.int64)
    uniq, inv = np.unique(agent_key, return_inverse=True)
    order = np.lexsort((frame, inv))
    inv, frame = inv[order], frame[order]
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = (inv[1:] != inv[:-1]) | (frame[1:] != frame[:-1])
    order, inv, frame = order[keep], inv[keep], frame[keep]
    counts = np.bincount(inv, minlength=len(uniq))
    offsets = np.zeros(len(uniq) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(counts)
    info = [agent_info[k] for k in uniq]
    if num_frames is None:
        num_frames = int(frame.max()) + 1 if len(frame) else 0
    return RunTracks(
        num_frames=int(num_frames),
        agent_ids=uniq,
        agent_class=np.array([i[0] for i in info], dtype=np.int8),
        agent_length=np.array([i[1] for i in info], dtype=np.float32),
        agent_width=np.array([i[2] for i in info], dtype=np.float32),
        agent_lr=np.array([i[3] for i in info], dtype=np.float32),
        track_offsets=offsets,
        track_frame=frame.astype(np.int32),
        track_xy=np.stack([np.asarray(x, np.float64)[order], np.asarray(y, np.float64)[order]], 1),
        track_heading=np.asarray(heading, np.float32)[order],
        track_speed=np.asarray(speed, np.float32)[order],
        **kw,
    )


# ---------------------------------------------------------------- quality

def flag_jumps(run: RunTracks, pos_tol: float = 0.6, speed_factor: float = 1.5,
               max_heading_step: float = 0.8) -> None:
    """Flag rows whose step from the previous row of the same agent is not
    physically plausible: a frame gap (teleport / vanish), a position step
    larger than speed_factor * max(v) * dt + pos_tol (e.g. a 3.2 m lane-change
    jump), or a heading step above max_heading_step rad at speed > 1 m/s.
    The flag is set on the row after the jump."""
    R = len(run.track_frame)
    if R < 2:
        return
    same = np.ones(R, dtype=bool)
    same[run.track_offsets[1:-1]] = False  # first row of each agent (except 0)
    same[0] = False
    df = np.zeros(R, dtype=np.int64)
    df[1:] = run.track_frame[1:] - run.track_frame[:-1]
    step = np.zeros(R)
    step[1:] = np.hypot(*(run.track_xy[1:] - run.track_xy[:-1]).T)
    vmax = np.zeros(R)
    vmax[1:] = np.maximum(run.track_speed[1:], run.track_speed[:-1])
    dpsi = np.zeros(R)
    dpsi[1:] = np.abs(wrap_angle(run.track_heading[1:].astype(np.float64) - run.track_heading[:-1]))
    gap = same & (df > 1)
    jump = same & (df == 1) & ((step > speed_factor * vmax * run.dt + pos_tol) |
                               ((dpsi > max_heading_step) & (vmax > 1.0)))
    run.track_flag[gap] |= FLAG_GAP
    run.track_flag[jump] |= FLAG_JUMP


def flag_collisions(run: RunTracks, collisions, before: int = 10, after: int = 30) -> None:
    """collisions: iterable of (frame, agent_id_a, agent_id_b). Both agents'
    rows from `before` frames before to `after` frames after the reported
    collision frame are flagged (after=None: to the end of the track)."""
    idx = {a: i for i, a in enumerate(run.agent_ids)}
    for f, a, b in collisions:
        for k in (a, b):
            i = idx.get(str(k))
            if i is None:
                continue
            s, e = run.track_offsets[i], run.track_offsets[i + 1]
            fr = run.track_frame[s:e]
            sel = (fr >= f - before) if after is None else ((fr >= f - before) & (fr <= f + after))
            run.track_flag[s:e][sel] |= FLAG_COLLISION


def boxes_overlap(c1, h1, l1, w1, c2, h2, l2, w2) -> np.ndarray:
    """Separating-axis test for oriented boxes, vectorised over leading dims.
    c: [..., 2], h: [...], l, w: broadcastable. Returns bool [...]."""
    def corners(c, h, l, w):
        ch, sh = np.cos(h), np.sin(h)
        fx, fy = ch * l / 2, sh * l / 2
        lx, ly = -sh * w / 2, ch * w / 2
        sx = np.array([1, 1, -1, -1])[..., :]
        sy = np.array([1, -1, -1, 1])
        px = c[..., 0, None] + fx[..., None] * sx + lx[..., None] * sy
        py = c[..., 1, None] + fy[..., None] * sx + ly[..., None] * sy
        return px, py
    c1, c2 = np.asarray(c1, float), np.asarray(c2, float)
    h1, h2 = np.broadcast_arrays(np.asarray(h1, float), np.asarray(h2, float))
    l1, w1, l2, w2 = (np.broadcast_to(np.asarray(v, float), h1.shape) for v in (l1, w1, l2, w2))
    p1x, p1y = corners(c1, h1, l1, w1)
    p2x, p2y = corners(c2, h2, l2, w2)
    sep = np.zeros(h1.shape, dtype=bool)
    for h in (h1, h1 + np.pi / 2, h2, h2 + np.pi / 2):
        ax, ay = np.cos(h)[..., None], np.sin(h)[..., None]
        q1 = p1x * ax + p1y * ay
        q2 = p2x * ax + p2y * ay
        sep |= (q1.max(-1) < q2.min(-1)) | (q2.max(-1) < q1.min(-1))
    return ~sep


# ---------------------------------------------------------------- segments

@dataclass
class SegmentIndex:
    start: np.ndarray          # [S] int32 first frame
    length: np.ndarray         # [S] int32 frames
    ego: np.ndarray            # [S] int32 agent index in the run
    agent_offsets: np.ndarray  # [S+1] int64
    agents: np.ndarray         # [sum] int32 agent indices (ego first)

    def __len__(self):
        return len(self.start)


def _frame_index(run: RunTracks):
    """Rows sorted by frame, with per-frame offsets."""
    order = np.argsort(run.track_frame, kind="stable")
    fo = np.zeros(run.num_frames + 1, dtype=np.int64)
    np.cumsum(np.bincount(run.track_frame, minlength=run.num_frames)[:run.num_frames], out=fo[1:])
    return order, fo


def cut_segments(run: RunTracks, seg_len: int = 40, stride: int = 20, egos_per_window: int = 2,
                 radius: float = 50.0, max_agents: int = 64, rng: np.random.Generator | None = None,
                 first_frame: int = 0, last_frame: int | None = None, overlap_shrink: float = 0.85,
                 min_ego_track_after: int = 0):
    """Cut fixed-length segments from a run.

    For each window [t0, t0+seg_len) (t0 = first_frame, first_frame+stride, ...)
    up to `egos_per_window` egos are drawn (without replacement) among agents
    present in every frame of the window (and, if min_ego_track_after > 0,
    for that many frames after it). Agents within `radius` m of the ego at
    some common frame are included (nearest `max_agents`, ego first).
    A candidate segment is dropped, and counted, if any included agent has a
    jump/gap flag or a collision flag inside the window, or if the ego's box
    (shrunk by `overlap_shrink`) overlaps another included box.
    Returns (SegmentIndex, drop_counts dict).
    """
    rng = rng or np.random.default_rng(0)
    last_frame = run.num_frames if last_frame is None else min(last_frame, run.num_frames)
    order, fo = _frame_index(run)
    agent_row = run.agent_of_row()
    first = run.track_frame[run.track_offsets[:-1]]
    last = run.track_frame[run.track_offsets[1:] - 1]
    starts, lens, egos, offs, ags = [], [], [], [0], []
    drops = {"jump": 0, "collision": 0, "overlap": 0}
    candidates_total = 0
    for t0 in range(first_frame, last_frame - seg_len + 1, stride):
        t1 = t0 + seg_len
        rows = order[fo[t0]:fo[t1]]
        if len(rows) == 0:
            continue
        ra = agent_row[rows]
        cnt = np.bincount(ra, minlength=run.num_agents)
        cand = np.nonzero((cnt == seg_len) & (last >= t1 - 1 + min_ego_track_after) & ~run.never_ego)[0]
        if len(cand) == 0:
            continue
        pick = rng.choice(cand, size=min(egos_per_window, len(cand)), replace=False)
        rf = run.track_frame[rows]
        for ego in np.sort(pick):
            candidates_total += 1
            lo = run.track_offsets[ego]
            s = lo + np.searchsorted(run.track_frame[lo:run.track_offsets[ego + 1]], t0)
            ego_xy = run.track_xy[s:s + seg_len]
            d = np.hypot(*(run.track_xy[rows] - ego_xy[rf - t0]).T)
            dmin = np.full(run.num_agents, np.inf)
            np.minimum.at(dmin, ra, d)
            near = np.nonzero(dmin <= radius)[0]
            near = near[near != ego]
            if len(near) > max_agents - 1:
                near = near[np.argsort(dmin[near], kind="stable")[:max_agents - 1]]
            members = np.concatenate([[ego], np.sort(near)]).astype(np.int32)
            inwin = np.isin(ra, members)
            fl = np.bitwise_or.reduce(run.track_flag[rows[inwin]]) if inwin.any() else 0
            if fl & (FLAG_JUMP | FLAG_GAP):
                drops["jump"] += 1
                continue
            if fl & FLAG_COLLISION:
                drops["collision"] += 1
                continue
            other = rows[inwin & (ra != ego)]
            if len(other):
                oa = agent_row[other]
                of = run.track_frame[other] - t0
                k = overlap_shrink
                hit = boxes_overlap(ego_xy[of], run.track_heading[s + of], k * run.agent_length[ego],
                                    k * run.agent_width[ego], run.track_xy[other], run.track_heading[other],
                                    k * run.agent_length[oa], k * run.agent_width[oa])
                if hit.any():
                    drops["overlap"] += 1
                    continue
            starts.append(t0)
            lens.append(seg_len)
            egos.append(ego)
            ags.append(members)
            offs.append(offs[-1] + len(members))
    drops["candidates"] = candidates_total
    idx = SegmentIndex(
        start=np.array(starts, dtype=np.int32), length=np.array(lens, dtype=np.int32),
        ego=np.array(egos, dtype=np.int32), agent_offsets=np.array(offs, dtype=np.int64),
        agents=np.concatenate(ags).astype(np.int32) if ags else np.zeros(0, np.int32))
    return idx, drops
