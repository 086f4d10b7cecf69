"""Rule-based traffic: cars that follow the map's lanes, keep their distance
and stop at red lights, as host-action agents of a scene.

    drivers = citra.traffic.LaneFollowers(m, ids, states, bodies, limits=model.info, seed=0)   # or .add(id, state, body)
    for _ in range(200):
        ids_now, states_now = sc.agent_states()
        sc.set_actions(drivers.ids, drivers.actions(ids_now, states_now, light_states))
        sc.step()

A baseline and a cheap background for hosts and environments (citra.gym's
`traffic="rules"`), not a model of human driving. Each driver:

- Route: the lane nearest to its start (within 90 degrees of its heading),
  continued at each lane's end by a successor drawn with the driver's own
  seeded generator, kept >= 80 m ahead.
- Steering: the box centre tracks the route's centre line (the route's
  curvature fed forward, heading and lateral errors fed back), aiming up to
  0.5 m inside curves so that the front corner stays on the road; the
  library's steering is the slip angle at the box centre.
- Speed: the intelligent driver model (IDM; Treiber, Hennecke & Helbing
  2000) toward the lane's speed limit (10 m/s where the map has none) times
  a per-driver factor U(0.85, 1.05), lowered in curves to a lateral
  acceleration of 2.5 m/s^2. The leader is the nearest agent (any agent in
  the scene, the host's too) whose centre lies within 1.5 m + half its
  width of the route's next 60 m; a red light's stop line on the route is a
  standing leader, and so is a yellow one the car can stop for at 3 m/s^2.
- Actions are clamped to the limits (`citra.ModelInfo`'s acceleration,
  deceleration and steering), as the library clamps every action.

What it does not do: change lanes, yield at junctions without lights, or
react to cars crossing its path before they are on it. Collisions at
unsignalised junctions therefore happen.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from .map import Map

DEFAULT_SPEED = 10.0       # m/s where a lane has no speed limit
SCAN = 60.0                # m of route scanned for leaders and stop lines
SWEPT_MARGIN = 0.3         # m beside a driver's half width: a box point this close to its path is in the way
CANDIDATES = 8             # nearest agents (not behind) tested as leaders
CONFLICT_HORIZON = 30.0    # m of path ahead tested for crossing and merging paths
CONFLICT_STEP = 2.0        # m between the tested path points
CONFLICT_DIST = 2.5        # m: paths this close conflict
ROUTE_AHEAD = 80.0         # m of route kept ahead of each driver
LATERAL_ACCEL = 2.5        # m/s^2 in curves
IDM = dict(a=1.5, b=3.0, headway=1.2, gap=2.0, delta=4.0)
YELLOW_BRAKE = 3.0         # m/s^2: stop for yellow when this suffices
K_LATERAL, K_HEADING = 0.35, 0.9  # 1/m^2, 1/m: steering feedback on the lateral and heading errors
INWARD_GAIN, INWARD_MAX = 3.0, 0.5  # m^2, m: aim inside curves by INWARD_GAIN * curvature, at most INWARD_MAX
PREVIEW = 0.3              # s: the route's curvature is read this far ahead


class LaneGraph:
    """The map's lanes as numpy polylines, and where stop lines cross them
    (made once per map; drivers on one map may share it)."""

    def __init__(self, m: Map):
        self.lanes = [m.lane(i) for i in range(m.lane_count)]
        self.speed = np.array([lane.speed_limit if math.isfinite(lane.speed_limit) else DEFAULT_SPEED
                               for lane in self.lanes])
        # every lane segment at once: its lane, start point, vector, arc length at its start
        seg_lane, seg_a, seg_d, seg_s = [], [], [], []
        for k, lane in enumerate(self.lanes):
            d = np.diff(lane.points, axis=0)
            seg_lane.append(np.full(len(d), k))
            seg_a.append(lane.points[:-1])
            seg_d.append(d)
            seg_s.append(np.concatenate([[0.0], np.cumsum(np.linalg.norm(d, axis=1))[:-1]]))
        lane_of = np.concatenate(seg_lane) if seg_lane else np.zeros(0, int)
        a0 = np.concatenate(seg_a) if seg_a else np.zeros((0, 2))
        d0 = np.concatenate(seg_d) if seg_d else np.zeros((0, 2))
        s0 = np.concatenate(seg_s) if seg_s else np.zeros(0)
        # stop lines crossing each lane in its direction (within 60 degrees): (arc length, light index)
        self.stops: list[list[tuple[float, int]]] = [[] for _ in self.lanes]
        for light in range(len(m.light_ids)):
            for line in m.light_stop_lines(light):
                a, e, direction = np.array(line.a), np.subtract(line.b, line.a), np.array(line.direction)
                den = d0[:, 0] * e[1] - d0[:, 1] * e[0]
                ok = np.abs(den) > 1e-12
                den = np.where(ok, den, 1.0)
                w = a - a0
                t = (w[:, 0] * e[1] - w[:, 1] * e[0]) / den          # along the lane segment
                u = (w[:, 0] * d0[:, 1] - w[:, 1] * d0[:, 0]) / den  # along the stop line
                seg_len = np.maximum(np.linalg.norm(d0, axis=1), 1e-12)
                along = (d0 @ direction) / seg_len > 0.5
                hit = ok & (t >= 0) & (t <= 1) & (u >= -0.05) & (u <= 1.05) & along
                first: dict[int, float] = {}
                for j in np.nonzero(hit)[0]:
                    first.setdefault(int(lane_of[j]), float(s0[j] + t[j] * seg_len[j]))
                for k, s in first.items():
                    self.stops[k].append((s, light))
        for st in self.stops:
            st.sort()


class _Route:
    """One driver's lanes ahead, as one polyline with arc lengths."""

    def __init__(self, graph: LaneGraph, lane: int, s: float, rng: np.random.Generator):
        self.graph, self.rng = graph, rng
        self.lanes: list[int] = []
        self.pts = np.zeros((0, 2))
        self.cum = np.zeros(0)
        self.stops: list[tuple[float, int]] = []       # (route arc length, light index)
        self.lane_start: list[float] = []              # route arc length where each lane starts
        self.lane_speed: list[float] = []
        self._samples = None
        self._append(lane)
        self.s = float(s)

    def _append(self, lane: int):
        pts = self.graph.lanes[lane].points
        if len(self.pts):
            base = float(self.cum[-1])
            if np.allclose(self.pts[-1], pts[0], atol=1e-6):
                pts = pts[1:]
            cum = base + np.cumsum(np.linalg.norm(np.diff(np.vstack([self.pts[-1:], pts]), axis=0), axis=1))
        else:
            base = 0.0
            cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        self.pts = np.vstack([self.pts, pts])
        self.cum = np.concatenate([self.cum, cum])
        self.stops += [(base + s, light) for s, light in self.graph.stops[lane]]
        self.lane_start.append(base)
        self.lane_speed.append(float(self.graph.speed[lane]))
        self.lanes.append(lane)
        self._samples = None

    def extend(self):
        while self.cum[-1] - self.s < ROUTE_AHEAD:
            succ = self.graph.lanes[self.lanes[-1]].successors
            if not succ:
                return
            self._append(int(succ[int(self.rng.integers(len(succ)))]))

    def samples(self) -> np.ndarray:
        """The route resampled every metre from its start, [M, 2] (made again
        only when the route grew or was trimmed)."""
        if self._samples is None:
            self._samples = self.point(np.arange(0.0, self.cum[-1] + 1e-9, 1.0))
        return self._samples

    def window(self, n: int) -> tuple[np.ndarray, int]:
        """n samples from 6 m behind the driver's progress on (the last one
        repeated past the route's end), and the index of the first."""
        pts = self.samples()
        i0 = max(0, min(int(self.s) - 6, len(pts) - 1))
        w = pts[i0:i0 + n]
        if len(w) < n:
            w = np.vstack([w, np.repeat(w[-1:], n - len(w), axis=0)])
        return w, i0

    def point(self, s):
        """Route points [len(s), 2] at arc lengths s (clamped to the route)."""
        s = np.clip(s, 0.0, self.cum[-1])
        return np.stack([np.interp(s, self.cum, self.pts[:, 0]), np.interp(s, self.cum, self.pts[:, 1])], -1)

    def speed_limit(self, s) -> float:
        return self.lane_speed[max(0, bisect.bisect_right(self.lane_start, s) - 1)]

    def trim(self):
        """Drops lanes left 20 m behind (keeps the arrays short on long drives)."""
        while len(self.lane_start) > 2 and self.lane_start[1] < self.s - 20.0:
            cut = self.lane_start[1]
            keep = self.cum >= cut - 1e-9
            self.pts, self.cum = self.pts[keep], self.cum[keep] - cut
            self.stops = [(s - cut, light) for s, light in self.stops if s >= cut]
            self.lane_start = [s - cut for s in self.lane_start[1:]]
            self.lane_speed = self.lane_speed[1:]
            self.lanes = self.lanes[1:]
            self.s -= cut
            self._samples = None


class LaneFollowers:
    """Rule-based drivers for agents `ids` of a scene on map `m` (see the
    module docs). `states` [n, 4] and `bodies` [n, 3] (length, width, rear
    axle offset) are the agents' at the start; `limits` is a citra.ModelInfo
    (or anything with max_acceleration, max_deceleration, max_steering);
    `seed` seeds the route choices and the drivers' speed factors."""

    def __init__(self, m: Map, ids=(), states=(), bodies=(), limits=None, seed: int = 0,
                 graph: LaneGraph | None = None):
        if limits is None:
            raise ValueError("limits: a citra.ModelInfo (the scene's model's), or an object with max_acceleration, "
                             "max_deceleration and max_steering")
        self.map = m
        self.graph = graph or LaneGraph(m)
        self.limits = (float(limits.max_deceleration), float(limits.max_acceleration), float(limits.max_steering))
        self._rng = np.random.default_rng(seed)
        self.ids = np.zeros(0, dtype=np.uint64)
        self.bodies = np.zeros((0, 3))
        self.factor = np.zeros(0)
        self.routes: list[_Route | None] = []
        states = np.asarray(states, dtype=np.float64).reshape(-1, 4)
        bodies = np.asarray(bodies, dtype=np.float64).reshape(-1, 3)
        ids = list(ids)
        if not (len(ids) == len(states) == len(bodies)):
            raise ValueError(f"{len(ids)} ids, {len(states)} states, {len(bodies)} bodies")
        for i, st, b in zip(ids, states, bodies):
            self.add(i, st, b)

    def add(self, agent_id: int, state, body) -> None:
        """Drives agent `agent_id` (a host-action agent of the scene) from
        `state` (x, y, heading, speed) with `body` (length, width, rear axle offset)."""
        if int(agent_id) in {int(i) for i in self.ids}:
            raise ValueError(f"agent {agent_id} already has a driver")
        st = np.asarray(state, dtype=np.float64).reshape(4)
        self.ids = np.append(self.ids, np.uint64(agent_id))
        self.bodies = np.vstack([self.bodies, np.asarray(body, dtype=np.float64).reshape(1, 3)])
        self.factor = np.append(self.factor, self._rng.uniform(0.85, 1.05))
        pos = self.map.nearest_lane(st[0], st[1], st[2], math.pi / 2)
        if pos is None:
            self.routes.append(None)          # no lane: it brakes to a stop
            return
        r = _Route(self.graph, pos.lane, pos.s, np.random.default_rng(self._rng.integers(2 ** 63)))
        r.extend()
        self.routes.append(r)

    def remove(self, agent_id: int) -> None:
        """Stops driving agent `agent_id` (the host takes it over)."""
        keep = self.ids != np.uint64(agent_id)
        if keep.all():
            raise ValueError(f"agent {agent_id} has no driver")
        self.routes = [r for r, k in zip(self.routes, keep) if k]
        self.ids, self.bodies, self.factor = self.ids[keep], self.bodies[keep], self.factor[keep]

    def actions(self, scene_ids, scene_states, light_states=None) -> np.ndarray:
        """float64 [n, 2] (acceleration, steering) for the drivers, from every
        agent's state in the scene (`Scene.agent_states()`: ids, states) and
        the lights (uint32 [lights] in the map's order; None: all off).
        Vectorised over the drivers: one numpy pass per step, Python only to
        grow each route and cut its window."""
        scene_ids = np.asarray(scene_ids, dtype=np.uint64)
        scene_states = np.asarray(scene_states, dtype=np.float64).reshape(-1, 4)
        row = {int(i): k for k, i in enumerate(scene_ids)}
        dec, acc, steer_max = self.limits
        out = np.zeros((len(self.ids), 2))
        out[:, 0] = -dec                                   # drivers without a lane brake to a stop
        live = [k for k, (i, r) in enumerate(zip(self.ids, self.routes)) if r is not None and int(i) in row]
        if not live:
            return out
        me = np.array([row[int(self.ids[k])] for k in live])
        x, y, h, v = scene_states[me].T
        L, lr = self.bodies[live, 0], self.bodies[live, 2]
        # boxes of the scene's agents: the drivers' own, 4.8 x 2 m for the others (a host's)
        lengths, widths = np.full(len(scene_ids), 4.8), np.full(len(scene_ids), 2.0)
        for k, i in enumerate(self.ids):
            j = row.get(int(i))
            if j is not None:
                lengths[j], widths[j] = self.bodies[k, 0], self.bodies[k, 1]

        # progress along each route (within 6 m behind .. 17 m ahead of the last)
        n_win = int(SCAN) + 26
        wins, i0s = zip(*(self.routes[k].window(n_win) for k in live))
        win, i0 = np.stack(wins), np.array(i0s, dtype=np.float64)          # [A, n_win, 2]
        a, d = win[:, :24], win[:, 1:25] - win[:, :24]
        L2 = np.maximum((d * d).sum(-1), 1e-12)
        p = np.stack([x, y], -1)[:, None, :]
        t = np.clip(((p - a) * d).sum(-1) / L2, 0.0, 1.0)
        dist = np.linalg.norm(a + t[..., None] * d - p, axis=-1)
        kk = dist.argmin(1)
        s_new = i0 + kk + t[np.arange(len(live)), kk]
        for n, k in enumerate(live):
            r = self.routes[k]
            r.s = max(r.s, float(s_new[n]))
        u = np.array([self.routes[k].s for k in live]) - i0                # progress in window samples

        # steering: path tracking of the box centre. With the steering held
        # the centre runs on a circle of curvature sin(steering) / lr while
        # the heading trails the path by that steering (the library's
        # bicycle), so the heading error is taken from that trailing
        # heading; the route's curvature is fed forward, the heading and
        # lateral errors fed back (stable for any positive gains). In curves
        # the centre aims up to INWARD_MAX m inside the lane's centre line,
        # as drivers do, so that the front corner stays on the road.
        foot, tangent = _at(win, u), _tangent_at(win, u)
        e_y = tangent[:, 0] * (y - foot[:, 1]) - tangent[:, 1] * (x - foot[:, 0])   # left of the route: +
        ahead = u + PREVIEW * np.maximum(v, 1.0)
        k_path = _wrap(_heading_at(win, ahead + 1.5) - _heading_at(win, ahead - 1.5)) / 3.0
        e_y = e_y - np.sign(k_path) * np.minimum(INWARD_MAX, INWARD_GAIN * np.abs(k_path))
        trail = np.arcsin(np.clip(lr * k_path, -1.0, 1.0))
        e_h = _wrap(h - (np.arctan2(tangent[:, 1], tangent[:, 0]) - trail))
        k_cmd = k_path - K_HEADING * e_h - K_LATERAL * e_y
        steer = np.clip(np.arcsin(np.clip(lr * k_cmd, -1.0, 1.0)), -steer_max, steer_max)

        # free speed: the lane's limit, lowered to what one can brake to before each curve ahead
        scan = np.arange(0.0, SCAN + 1e-9, 1.0)
        pts = _at(win, u[:, None] + scan[None, :])                         # [A, 61, 2]
        step = np.diff(pts, axis=1)
        dh = np.abs(_wrap(np.diff(np.arctan2(step[..., 1], step[..., 0]), axis=1)))   # rad per metre [A, 59]
        curv = _smooth(dh, 5)
        v_curve = np.sqrt(LATERAL_ACCEL / np.maximum(curv, 1e-4))
        reach = np.sqrt(v_curve ** 2 + 2 * IDM["b"] * np.maximum(scan[1:-1] - 2.0, 0.0))
        limit = np.array([self.routes[k].speed_limit(self.routes[k].s) for k in live]) * self.factor[live]
        v0 = np.minimum(limit, reach.min(1))

        # leaders: the nearest agent with a box point in my path's swept width
        # on the next SCAN metres, among the CANDIDATES nearest agents ahead of me
        A, N = len(live), len(scene_states)
        rx = scene_states[None, :, 0] - x[:, None]                                   # [A, N]
        ry = scene_states[None, :, 1] - y[:, None]
        dist2 = rx * rx + ry * ry
        ahead_of_me = rx * np.cos(h)[:, None] + ry * np.sin(h)[:, None] > 0.0
        dist2[np.arange(A), me] = np.inf
        far = dist2 > (SCAN + 10.0) ** 2
        near2 = np.where(ahead_of_me & ~far, dist2, np.inf)   # a leader's centre is ahead of mine (at a merge the one behind yields)
        c = min(CANDIDATES, N)
        cand = np.argpartition(near2, c - 1, axis=1)[:, :c]                            # [A, c]
        real = np.isfinite(np.take_along_axis(near2, cand, 1))
        ahead = pts[:, 1:]                                                           # 1 .. SCAN m
        ax, ay = ahead[..., 0], ahead[..., 1]                                        # [A, S]
        # a cheap test on centres first (within reach of the box's half diagonal), then the boxes
        reach = 0.5 * self.bodies[live, 1] + SWEPT_MARGIN
        diag = 0.5 * np.hypot(lengths, widths)
        cx, cy = scene_states[cand, 0], scene_states[cand, 1]                        # [A, c]
        dx, dy = ax[:, :, None] - cx[:, None, :], ay[:, :, None] - cy[:, None, :]   # [A, S, c]
        maybe = ((dx * dx + dy * dy) < ((reach[:, None] + diag[cand]) ** 2)[:, None, :]).any(1) & real
        gaps = np.full((A, c), np.inf)
        pa, pc = np.nonzero(maybe)
        if len(pa):
            box = _box_points(scene_states[cand[pa, pc]], lengths[cand[pa, pc]], widths[cand[pa, pc]])   # [P, 5, 2]
            bx = ax[pa][:, :, None] - box[:, None, :, 0]                               # [P, S, 5]
            by = ay[pa][:, :, None] - box[:, None, :, 1]
            on = ((bx * bx + by * by) < (reach[pa] ** 2)[:, None, None]).any(-1)      # [P, S]
            hit = on.any(1)
            gaps[pa[hit], pc[hit]] = on[hit].argmax(1) + 1.0 - 0.5 * L[pa[hit]]
        rel = np.cos(scene_states[cand, 2] - h[:, None])                              # [A, c]
        gaps = np.where((rel > -0.5) | (gaps < 10.0), gaps, np.inf)       # oncoming cars far ahead in a bend: no
        jj = gaps.argmin(1)
        rows = np.arange(A)
        gap = gaps[rows, jj]
        lead_v = scene_states[cand[rows, jj], 3] * np.maximum(rel[rows, jj], 0.0)

        # stop lines on the route showing red, or yellow that one can stop for
        held = np.full(A, np.inf)                    # where a light holds the driver (m from its centre)
        if light_states is not None:
            for n, k in enumerate(live):
                r = self.routes[k]
                for s_stop, light in r.stops:
                    ds = s_stop - r.s - 0.5 * L[n]                         # from the front bumper
                    if ds < 0.0:                                           # already across: go on
                        continue
                    if ds > SCAN:
                        break
                    state = int(light_states[light])
                    if state == 1 or (state == 2 and v[n] * v[n] / (2 * max(ds, 0.1)) <= YELLOW_BRAKE):
                        held[n] = ds + 0.5 * L[n]
                        if ds - 0.5 < gap[n]:
                            gap[n], lead_v[n] = max(ds - 0.5, 0.05), 0.0
                    break

        # junctions: where two paths cross or merge, the one that would get
        # there later (first come, first served; ties by id) waits before it
        wait = self._conflicts(live, me, pts, v, L, held, scene_ids, scene_states, dist2, ahead_of_me)
        # why each driver brakes, for hosts that debug traffic: gaps (m) to the leader, a light, a wait point
        self.last = {"ids": self.ids[live], "leader_gap": gap.copy(), "light_gap": np.where(np.isfinite(held), held - 0.5 * L, np.inf),
                     "wait_gap": wait.copy(), "free_speed": v0.copy()}
        closer = wait < gap
        gap = np.where(closer, wait, gap)
        lead_v = np.where(closer, 0.0, lead_v)

        for k in live:                                                     # routes grow for the next step
            self.routes[k].extend()
            self.routes[k].trim()
        out[live, 0] = np.clip(_idm(v, v0, gap, lead_v), -dec, acc)
        out[live, 1] = steer
        return out


    def _conflicts(self, live, me, pts, v, L, held, scene_ids, scene_states, dist2, ahead_of_me) -> np.ndarray:
        """For each live driver, the gap (m, front bumper to the wait point) at
        which it must wait for an agent whose path crosses or merges into its
        own within CONFLICT_HORIZON m and who gets there first; inf where none."""
        A, N = len(live), len(scene_states)
        step = int(CONFLICT_STEP)
        n_pts = int(CONFLICT_HORIZON / CONFLICT_STEP) + 1
        mine = pts[:, ::step][:, :n_pts]                                   # [A, n, 2] from 0 m on
        # every agent's path ahead: a driver's route, a straight line for the others (a host's car)
        h = scene_states[:, 2]
        dist = np.arange(n_pts) * CONFLICT_STEP
        paths = scene_states[:, None, :2] + dist[None, :, None] * np.stack([np.cos(h), np.sin(h)], -1)[:, None, :]
        paths[me] = mine
        is_driver = np.zeros(N, bool)
        is_driver[me] = True
        held_of = np.full(N, np.inf)
        held_of[me] = held
        speed = scene_states[:, 3]
        # candidates: the nearest agents within reach, not behind the driver
        # (nobody waits for one behind it: that one follows, or merges in behind)
        d2 = np.where(ahead_of_me & (dist2 <= (2 * CONFLICT_HORIZON) ** 2), dist2, np.inf)
        c = min(CANDIDATES, N)
        cand = np.argpartition(d2, c - 1, axis=1)[:, :c]
        real = np.isfinite(np.take_along_axis(d2, cand, 1))
        theirs = paths[cand]                                               # [A, c, n, 2]
        dx = mine[:, None, :, None, 0] - theirs[:, :, None, :, 0]
        dy = mine[:, None, :, None, 1] - theirs[:, :, None, :, 1]
        close = ((dx * dx + dy * dy) < CONFLICT_DIST ** 2) & real[:, :, None, None]   # [A, c, n_mine, n_theirs]
        out = np.full(A, np.inf)
        a, ci = np.nonzero(close.any((2, 3)))
        if not len(a):
            return out
        o = cand[a, ci]
        flat = close[a, ci].reshape(len(a), -1).argmax(1)                  # the first point on my path, then on theirs
        p, q = flat // n_pts, flat % n_pts
        di, dj = p * CONFLICT_STEP, q * CONFLICT_STEP
        # directions of both paths there: nearly the same = following (the leader rule's case)
        last = n_pts - 1
        u = mine[a, np.minimum(p + 1, last)] - mine[a, np.maximum(p - 1, 0)]
        w = paths[o, np.minimum(q + 1, last)] - paths[o, np.maximum(q - 1, 0)]
        nu, nw = np.linalg.norm(u, axis=1), np.linalg.norm(w, axis=1)
        cos = (u * w).sum(1) / np.maximum(nu * nw, 1e-12)
        crossing = (nu > 1e-6) & (nw > 1e-6) & (cos <= math.cos(math.radians(20)))
        committed = di < 0.5 * L[a] + 1.0                                   # already in it: go on
        held_first = is_driver[o] & (held_of[o] <= dj)                     # a light holds the other first
        ti, tj = di / np.maximum(v[a], 2.0), dj / np.maximum(speed[o], 2.0)
        first = (tj < ti) | ((tj == ti) & (scene_ids[o] < scene_ids[me[a]]))
        yield_ = crossing & ~committed & ~held_first & first
        np.minimum.at(out, a[yield_], (di - 0.5 * L[a] - CONFLICT_DIST)[yield_])
        return np.maximum(out, 0.05)


def _at(win, u):
    """Points of windows win [A, n, 2] at fractional sample positions u [A] or [A, m]."""
    u = np.clip(u, 0.0, win.shape[1] - 1.000001)
    i = np.floor(u).astype(np.int64)
    f = (u - i)[..., None]
    rows = np.arange(win.shape[0]).reshape((-1,) + (1,) * (u.ndim - 1))
    return win[rows, i] * (1.0 - f) + win[rows, i + 1] * f


def _box_points(states, lengths, widths):
    """The four corners and the centre of each box, [N, 5, 2]."""
    c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
    fx, fy = 0.5 * lengths * c, 0.5 * lengths * s          # half length along the heading
    lx, ly = -0.5 * widths * s, 0.5 * widths * c           # half width to the left
    x, y = states[:, 0], states[:, 1]
    px = np.stack([x + fx + lx, x + fx - lx, x - fx + lx, x - fx - lx, x], 1)
    py = np.stack([y + fy + ly, y + fy - ly, y - fy + ly, y - fy - ly, y], 1)
    return np.stack([px, py], -1)


def _tangent_at(win, u):
    a, b = _at(win, u - 0.5), _at(win, u + 0.5)
    d = b - a
    return d / np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]


def _heading_at(win, u):
    a, b = _at(win, u - 0.5), _at(win, u + 0.5)
    return np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _smooth(a, n: int):
    """Mean over a centred window of n samples along the last axis (shorter at the ends)."""
    c = np.cumsum(np.pad(a, [(0, 0)] * (a.ndim - 1) + [(1, 0)]), axis=-1)
    m = a.shape[-1]
    lo = np.clip(np.arange(m) - n // 2, 0, m)
    hi = np.clip(np.arange(m) + n // 2 + 1, 0, m)
    return (c[..., hi] - c[..., lo]) / (hi - lo)


def _idm(v, v0, gap, lead_v):
    """The intelligent driver model's acceleration (arrays; gap inf: free road)."""
    p = IDM
    free = 1.0 - (v / np.maximum(v0, 0.1)) ** p["delta"]
    s_star = p["gap"] + np.maximum(0.0, v * p["headway"] + v * (v - lead_v) / (2 * math.sqrt(p["a"] * p["b"])))
    return p["a"] * (free - np.where(np.isfinite(gap), (s_star / np.maximum(gap, 0.1)) ** 2, 0.0))
