"""torchdrivesim's CARLA Lanelet2 towns: files, lane centre lines, spawns, lights.

The library has no lane API yet (issue 12), so the few lane facts the
evaluation needs are computed here from the `.osm` file, in the library's
frame, and checked against the library (tests/test_eval_gate.py: centre
lines must be on road by the library's own off-road test, and a car
driven along a lane through a red stop line must be flagged by the
library's red-light test, which uses the lane direction the library
derived).

Source: the PyPI wheel `torchdrivesim==0.2.3`, downloaded at run time with
`pip download --no-deps` into a cache folder ($CITRA_TDS_CACHE, default
onnx/datasets/_cache, ignored by git); the files of one town are extracted
from the zip into that folder (the library's loader needs a path). Nothing
from the wheel is committed.

Frame (as the library's Lanelet2 loader, src/map/lanelet2.rs, with
`left_handed` and origin 0,0; NOTES.md sections 4 and 7): node lat/lon ->
lanelet2's UtmProjector(Origin(0, 0)) local x, y (that is CARLA's own x, y,
y pointing south), bounds aligned as lanelet2's `geometry::align` with the
sides judged in the mirrored frame, then y -> -y. The travel direction of
a lanelet is that of its aligned bounds; its centre line is the lanelet's
`centerline` way (torchdrivesim's files carry one), oriented along the
travel direction.

Successors: lanelet B follows A when B's aligned bounds start where A's
end (both end points within 0.2 m; CARLA duplicates shared borders, so
node ids are not enough).

Only the towns in TOWNS are ever loaded: the other CARLA towns of the wheel are reserved for an acceptance test
outside this repository (issue 10, "Reserved maps"): `check_town` refuses
them and nothing here ever reads their files.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ONNX = Path(__file__).resolve().parents[1]
TDS_VERSION = "0.2.3"
# The allow-list (TOWNS, check_town) is the citra package's, shared with citra.gym:
# anything else is refused, so the towns kept for the outside acceptance test
# are never named here and can never be loaded.
from citra.torchdrive import TOWNS, check_town  # noqa: E402,F401
from citra.types import LightState  # noqa: E402
SUCCESSOR_TOLERANCE = 0.2     # m: end points this close are the same point


# --- files ----------------------------------------------------------------------

def cache_dir() -> Path:
    return Path(os.environ.get("CITRA_TDS_CACHE", ONNX / "datasets" / "_cache"))


def fetch_wheel() -> Path:
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    whl = d / f"torchdrivesim-{TDS_VERSION}-py3-none-any.whl"
    if not whl.exists():
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "-q", f"torchdrivesim=={TDS_VERSION}",
                        "-d", str(d)], check=True)
    return whl


@dataclass
class TownFiles:
    town: str
    osm: Path
    stoplines: Path
    controller: Path


def town_files(town: str) -> TownFiles:
    """The town's .osm, stop lines and light controller, extracted from the
    wheel into the cache (once)."""
    town = check_town(town)
    whl = fetch_wheel()
    out = cache_dir() / f"torchdrivesim-{TDS_VERSION}" / f"carla_{town}"
    names = {"osm": f"carla_{town}.osm", "stoplines": f"carla_{town}_stoplines.json",
             "controller": f"carla_{town}_traffic_light_controller.json"}
    if not all((out / n).exists() for n in names.values()):
        out.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(whl) as z:
            for n in names.values():
                tmp = out / (n + ".part")
                tmp.write_bytes(z.read(f"torchdrivesim/resources/maps/carla_{town}/{n}"))
                tmp.replace(out / n)      # atomic: parallel workers never read half a file
    return TownFiles(town, *(out / names[k] for k in ("osm", "stoplines", "controller")))


# --- projection: lanelet2's UtmProjector(Origin(0, 0)) ------------------------------

_A, _F, _K0 = 6378137.0, 1.0 / 298.257223563, 0.9996


def _krueger():
    n = _F / (2 - _F)
    n2, n3 = n * n, n ** 3
    n4, n5, n6 = n2 * n2, n2 * n3, n3 * n3
    rect = _A / (1 + n) * (1 + n2 / 4 + n4 / 64 + n6 / 256)
    alpha = [n / 2 - 2 * n2 / 3 + 5 * n3 / 16 + 41 * n4 / 180 - 127 * n5 / 288 + 7891 * n6 / 37800,
             13 * n2 / 48 - 3 * n3 / 5 + 557 * n4 / 1440 + 281 * n5 / 630 - 1983433 * n6 / 1935360,
             61 * n3 / 240 - 103 * n4 / 140 + 15061 * n5 / 26880 + 167603 * n6 / 181440,
             49561 * n4 / 161280 - 179 * n5 / 168 + 6601661 * n6 / 7257600,
             34729 * n5 / 80640 - 3418889 * n6 / 1995840,
             212378941 * n6 / 319334400]
    return math.sqrt(_F * (2 - _F)), _K0 * rect, alpha


def transverse_mercator(lon0, lat, lon):
    """Krueger's series to 6th order (Karney 2011, eq. 35): x east of the
    central meridian lon0, y north of the equator, metres, scale 0.9996."""
    e, k0a, alpha = _krueger()
    lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
    phi, dlon = np.radians(lat), np.radians(lon - lon0)
    tau = np.tan(phi)
    sig = np.sinh(e * np.arctanh(e * tau / np.hypot(tau, 1)))
    taup = tau * np.hypot(sig, 1) - sig * np.hypot(tau, 1)
    xip = np.arctan2(taup, np.cos(dlon))
    etap = np.arcsinh(np.sin(dlon) / np.hypot(taup, np.cos(dlon)))
    xi, eta = xip.copy(), etap.copy()
    for j, a in enumerate(alpha):
        k = 2.0 * (j + 1)
        xi = xi + a * np.sin(k * xip) * np.cosh(k * etap)
        eta = eta + a * np.cos(k * xip) * np.sinh(k * etap)
    return k0a * eta, k0a * xi


def local_xy(lat, lon):
    """lanelet2's UtmProjector(Origin(0, 0)).forward: every point projected in
    the origin's zone (31, central meridian 3 E), minus the origin's projection."""
    x0, y0 = transverse_mercator(3.0, 0.0, 0.0)
    x, y = transverse_mercator(3.0, lat, lon)
    return x - x0, y - y0


# --- lanes ----------------------------------------------------------------------------

def _signed_distance(line, p):
    """Distance of p to a polyline, positive on its left (nearest segment)."""
    a, b = line[:-1], line[1:]
    d = b - a
    L2 = np.maximum((d * d).sum(1), 1e-18)
    t = np.clip(((p - a) * d).sum(1) / L2, 0, 1)
    q = a + d * t[:, None]
    dist = np.linalg.norm(p - q, axis=1)
    k = int(np.argmin(dist))
    cross = d[k, 0] * (p[1] - a[k, 1]) - d[k, 1] * (p[0] - a[k, 0])
    return dist[k] * (1.0 if cross >= 0 else -1.0)


def _middle(line):
    return line[len(line) // 2] if len(line) > 2 else 0.5 * (line[0] + line[-1])


def align(left, right, hand):
    """lanelet2's geometry::align, as the library does it (hand -1: sides
    judged in the y-mirrored frame)."""
    if not (hand * _signed_distance(left, _middle(right)) < 0.0):
        left = left[::-1]
    if not (hand * _signed_distance(right, _middle(left)) > 0.0):
        right = right[::-1]
    return left, right


def _polyline_length(p):
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


@dataclass
class Lane:
    id: int
    centre: np.ndarray          # [n, 2], library frame, in the travel direction
    left: np.ndarray
    right: np.ndarray
    intersection: bool
    length: float
    successors: list = field(default_factory=list)   # indices into Lanes.lanes


@dataclass
class StopLine:
    light_id: str               # the map's light id (the regulatory element's relation id)
    a: np.ndarray               # library frame
    b: np.ndarray
    mid_source: np.ndarray      # the midpoint in the source (CARLA) frame, for matching torchdrivesim's stop lines


class Lanes:
    """Lanelet centre lines, successors and traffic-light stop lines of a
    Lanelet2 file, in the library's frame."""

    def __init__(self, osm_path, left_handed=True):
        root = ET.parse(osm_path).getroot()
        ids, lat, lon = [], [], []
        for n in root.iter("node"):
            ids.append(int(n.get("id")))
            lat.append(float(n.get("lat")))
            lon.append(float(n.get("lon")))
        x, y = local_xy(np.array(lat), np.array(lon))
        node = dict(zip(ids, np.stack([x, y], 1)))
        ways = {int(w.get("id")): np.array([node[int(nd.get("ref"))] for nd in w.iter("nd")]) for w in root.iter("way")}
        hand = -1.0 if left_handed else 1.0
        mirror = np.array([1.0, -1.0 if left_handed else 1.0])
        self.lanes: list[Lane] = []
        self.stop_lines: list[StopLine] = []
        self.light_ids: list[str] = []
        self.light_users: dict[str, list[int]] = {}    # light id -> lanes listing it as a regulatory element
        for rel in root.iter("relation"):
            tags = {t.get("k"): t.get("v") for t in rel.iter("tag")}
            members = [(m.get("type"), int(m.get("ref")), m.get("role")) for m in rel.iter("member")]
            role = lambda r: [ways[i] for k, i, ro in members if k == "way" and ro == r]
            if tags.get("type") == "lanelet" and tags.get("subtype", "road") == "road":
                left, right = align(role("left")[0], role("right")[0], hand)
                cl = role("centerline")
                c = cl[0] if cl else 0.5 * (left[[0, -1]] + right[[0, -1]])
                start = 0.5 * (left[0] + right[0])
                if np.linalg.norm(c[-1] - start) < np.linalg.norm(c[0] - start):
                    c = c[::-1]
                c, left, right = c * mirror, left * mirror, right * mirror
                for k, i, ro in members:
                    if k == "relation" and ro == "regulatory_element":
                        self.light_users.setdefault(str(i), []).append(len(self.lanes))
                self.lanes.append(Lane(int(rel.get("id")), c, left, right, tags.get("is_intersection") == "yes",
                                       _polyline_length(c)))
            elif tags.get("type") == "regulatory_element" and tags.get("subtype") == "traffic_light":
                lid = rel.get("id")
                self.light_ids.append(lid)
                for line in role("ref_line"):
                    self.stop_lines.append(StopLine(lid, line[0] * mirror, line[-1] * mirror, 0.5 * (line[0] + line[-1])))
        self._link()
        self._index()

    def _link(self):
        starts = np.array([[*l.left[0], *l.right[0]] for l in self.lanes])
        for l in self.lanes:
            end = np.array([*l.left[-1], *l.right[-1]])
            d = np.maximum(np.linalg.norm(starts[:, :2] - end[:2], axis=1), np.linalg.norm(starts[:, 2:] - end[2:], axis=1))
            l.successors = [int(k) for k in np.nonzero(d <= SUCCESSOR_TOLERANCE)[0] if self.lanes[k] is not l]

    def _index(self):
        a, b, lane, s0 = [], [], [], []
        for k, l in enumerate(self.lanes):
            seg = np.linalg.norm(np.diff(l.centre, axis=0), axis=1)
            a.append(l.centre[:-1])
            b.append(l.centre[1:])
            lane.append(np.full(len(seg), k))
            s0.append(np.concatenate([[0.0], np.cumsum(seg)[:-1]]))
        self.a, self.b = np.concatenate(a), np.concatenate(b)
        self.seg_lane, self.seg_s0 = np.concatenate(lane), np.concatenate(s0)
        d = self.b - self.a
        self.seg_len = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        self.seg_dir = d / self.seg_len[:, None]

    # -- queries --

    def nearest(self, p, hint=None, radius=2.5):
        """(lane index, arc length s on it, closest centre point, lane heading)
        of the centre line nearest p; with `hint` (a direction), the one best
        aligned with it among those within `radius`."""
        p = np.asarray(p, dtype=np.float64)
        t = np.clip(((p - self.a) * self.seg_dir).sum(1), 0, self.seg_len)
        q = self.a + self.seg_dir * t[:, None]
        dist = np.linalg.norm(q - p, axis=1)
        cand = np.nonzero(dist <= radius)[0]
        if hint is None or len(cand) == 0:
            k = int(np.argmin(dist))
        else:
            h = np.asarray(hint, dtype=np.float64)
            h = h / max(np.linalg.norm(h), 1e-9)
            k = int(cand[np.argmax(self.seg_dir[cand] @ h - 0.05 * dist[cand])])
        return (int(self.seg_lane[k]), float(self.seg_s0[k] + t[k]), q[k],
                float(math.atan2(self.seg_dir[k, 1], self.seg_dir[k, 0])))

    def project(self, p, hint=None, radius=2.5):
        """ood.LaneIndex's interface: (closest centre point, lane direction)."""
        _, _, q, h = self.nearest(p, hint, radius)
        return q, h

    def route(self, lane: int, s: float, length: float, rng) -> np.ndarray | None:
        """The centre line from arc length s of `lane` on through successors
        (each chosen by rng) for at least `length` m; None at a dead end."""
        l = self.lanes[lane]
        pts = [point_at(l.centre, s)]
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(l.centre, axis=0), axis=1))])
        pts += list(l.centre[cum > s + 1e-6])
        total = l.length - s
        k = lane
        while total < length:
            succ = self.lanes[k].successors
            if not succ:
                return None
            k = succ[int(rng.integers(len(succ)))]
            nxt = self.lanes[k]
            pts += list(nxt.centre[1:])
            total += nxt.length
        return np.array(pts)

    def stop_line_distance(self, p) -> float:
        """Distance from p to the nearest stop line (inf without any)."""
        if not self.stop_lines:
            return math.inf
        a = np.array([s.a for s in self.stop_lines])
        d = np.array([s.b for s in self.stop_lines]) - a
        t = np.clip(((p - a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
        return float(np.linalg.norm(a + d * t[:, None] - p, axis=1).min())


def point_at(line, s):
    """The point at arc length s along a polyline (clamped to its ends)."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = float(np.clip(s, 0.0, cum[-1]))
    k = int(min(np.searchsorted(cum, s, side="right") - 1, len(seg) - 1))
    u = (s - cum[k]) / max(seg[k], 1e-9)
    return line[k] + u * (line[k + 1] - line[k])


def resample(line, step):
    """Points every `step` m along a polyline, from its start (excluded) on."""
    L = _polyline_length(line)
    return np.array([point_at(line, s) for s in np.arange(step, L + 1e-9, step)])


def heading_of(line, s=0.0, ds=1.0):
    p, q = point_at(line, s), point_at(line, s + ds)
    return float(math.atan2(q[1] - p[1], q[0] - p[0]))


# --- spawns ---------------------------------------------------------------------------

@dataclass
class Spawn:
    state: np.ndarray          # x, y, heading, speed
    route: np.ndarray          # centre line ahead, from the start point
    waypoints: np.ndarray      # [4, 2]
    lane: int


def spawn_cars(lanes: Lanes, n: int, rng, min_gap=10.0, route_len=200.0, waypoint_every=20.0, n_waypoints=4,
               speed=(0.0, 8.0), centre=None, radius=None, avoid=(), stop_line_clearance=8.0, max_tries=None):
    """Up to n cars on lane centre lines (not on junction lanelets, where
    crossing lanes overlap), each >= min_gap m from every other car and from
    the points in `avoid`, >= stop_line_clearance m from any stop line (a car
    placed on a red stop line would run it at its first step), with a route
    of route_len m through successors and n_waypoints waypoints every
    waypoint_every m along it. Lanelets are drawn in proportion to their
    length; with `centre`/`radius` only points within radius of centre."""
    cand = [k for k, l in enumerate(lanes.lanes) if not l.intersection and l.length > 1.0]
    if centre is not None:
        c = np.asarray(centre, dtype=np.float64)
        cand = [k for k in cand if np.linalg.norm(lanes.lanes[k].centre - c, axis=1).min() <= radius]
    if not cand:
        return []
    w = np.array([lanes.lanes[k].length for k in cand])
    w = w / w.sum()
    placed = [np.asarray(p, dtype=np.float64) for p in avoid]
    out = []
    tries = 0
    max_tries = max_tries or 50 * n
    while len(out) < n and tries < max_tries:
        tries += 1
        k = cand[int(rng.choice(len(cand), p=w))]
        l = lanes.lanes[k]
        s = float(rng.random() * l.length)
        p = point_at(l.centre, s)
        if centre is not None and np.linalg.norm(p - c) > radius:
            continue
        if placed and min(np.linalg.norm(p - q) for q in placed) < min_gap:
            continue
        if lanes.stop_line_distance(p) < stop_line_clearance:
            continue
        route = lanes.route(k, s, route_len, rng)
        if route is None:
            continue
        h = heading_of(route, 0.0)
        v = float(rng.uniform(*speed))
        wps = np.array([point_at(route, waypoint_every * (j + 1)) for j in range(n_waypoints)])
        out.append(Spawn(np.array([p[0], p[1], h, v]), route, wps, k))
        placed.append(p)
    return out


# --- lights ---------------------------------------------------------------------------

# torchdrivesim's controllers played by the library: the citra package's
# (shared with the Gymnasium environment citra.gym).
from citra.torchdrive import LightProgram  # noqa: E402,F401


# --- pure pursuit ---------------------------------------------------------------------

class PurePursuit:
    """The floor: a host-driven car that follows its route's centre line with
    pure pursuit and a proportional speed controller towards the target
    speed. It ignores other cars and lights. Kinematic bicycle about the
    rear axle (the pursuit's reference point), dt 0.1 s, steering within
    +-0.6 rad, wheelbase 0.6 L.

    Lookahead: 6 m, shortened in curves. Pure pursuit with lookahead l on an
    arc of radius R cuts the corner by R - sqrt(R^2 - l^2); CARLA's junction
    turns (R ~ 8 m) would take the box over the inner kerb with l = 6 m, so
    l = min(6, sqrt(0.8 R)), which keeps the cut near 0.4 m (at least 2.5 m)."""

    def __init__(self, route, body, target_speed=8.0, lookahead=6.0, min_lookahead=2.5, wheelbase_factor=0.6,
                 max_steer=0.6, accel=(-4.0, 2.0), gain=1.0):
        self.route = np.asarray(route, dtype=np.float64)
        self.seg = np.diff(self.route, axis=0)
        self.seg_len = np.maximum(np.linalg.norm(self.seg, axis=1), 1e-9)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.L, self.lr = float(body[0]), float(body[2])
        self.wheelbase = wheelbase_factor * self.L
        self.vt, self.la, self.la_min = target_speed, lookahead, min_lookahead
        self.max_steer, self.accel, self.gain = max_steer, accel, gain
        self.s = None            # progress along the route (monotone: never snaps back to a crossing part)

    def _progress(self, p):
        # the nearest route point within a window ahead of the last progress
        if self.s is None:
            lo, hi = 0, int(np.searchsorted(self.cum, 10.0)) + 1
        else:
            lo = max(0, int(np.searchsorted(self.cum, self.s - 1.0)) - 1)
            hi = int(np.searchsorted(self.cum, self.s + 15.0)) + 1
        hi = max(lo + 1, min(len(self.route) - 1, hi))
        a, d, L = self.route[lo:hi], self.seg[lo:hi], self.seg_len[lo:hi]
        t = np.clip(((p - a) * d).sum(1) / (L * L), 0.0, 1.0)
        dist = np.linalg.norm(a + t[:, None] * d - p, axis=1)
        k = int(np.argmin(dist))
        best = float(self.cum[lo + k] + t[k] * L[k])
        self.s = best if self.s is None else max(self.s, best)
        return self.s

    def _lookahead(self, s):
        h0, h1 = heading_of(self.route, s, 1.0), heading_of(self.route, s + self.la - 1.0, 1.0)
        turn = abs((h1 - h0 + math.pi) % (2 * math.pi) - math.pi)
        radius = (self.la - 1.0) / max(turn, 1e-6)
        return float(np.clip(math.sqrt(0.8 * radius), self.la_min, self.la))

    def step(self, state, dt=0.1, speed_cap=math.inf, max_brake=8.0):
        """The next state; `speed_cap`: a speed not to exceed after the step
        (braking up to max_brake m/s^2 to keep it)."""
        x, y, h, v = state
        rx, ry = x - self.lr * math.cos(h), y - self.lr * math.sin(h)
        s = self._progress(np.array([rx, ry]))
        la = self._lookahead(s)
        target = point_at(self.route, s + la)
        alpha = math.atan2(target[1] - ry, target[0] - rx) - h
        ld = max(float(np.hypot(target[0] - rx, target[1] - ry)), 1e-3)
        steer = float(np.clip(math.atan2(2.0 * self.wheelbase * math.sin(alpha), ld), -self.max_steer, self.max_steer))
        a = float(np.clip(self.gain * (self.vt - v), *self.accel))
        if speed_cap < math.inf:
            a = max(min(a, (speed_cap - v) / dt), -max_brake)
        v2 = max(0.0, v + a * dt)
        rx += v2 * math.cos(h) * dt
        ry += v2 * math.sin(h) * dt
        h2 = h + v2 / self.wheelbase * math.tan(steer) * dt
        return np.array([rx + self.lr * math.cos(h2), ry + self.lr * math.sin(h2), h2, v2])


class LawfulPurePursuit(PurePursuit):
    """The floor that obeys lights: PurePursuit, braking to stop with its
    front `margin` m before each stop line on its route whose light shows
    red (or yellow, where it can still stop at `comfort` m/s^2; past that it
    goes on). It still ignores other cars. A red it cannot stop for any more
    (it would need more than `hard` m/s^2) it runs. This is what a driver who
    keeps the law can score on the towns' waypoints in 20 s: where the
    plain floor runs a red light, this one waits."""

    def __init__(self, route, body, stop_lines, target_speed=8.0, margin=1.0, comfort=3.0, hard=8.0, **kw):
        super().__init__(route, body, target_speed, **kw)
        self.front = float(body[2]) + 0.5 * float(body[0])     # rear axle to the front bumper
        self.margin, self.comfort, self.hard = margin, comfort, hard
        self.crossings = route_crossings(self.route, self.cum, stop_lines)
        self.going = set()      # crossings it decided to pass on yellow (or an unstoppable red)

    def step(self, state, lights=None, dt=0.1):
        x, y, h, v = state
        s = self._progress(np.array([x - self.lr * math.cos(h), y - self.lr * math.sin(h)]))
        cap = math.inf
        for k, (sc, light) in enumerate(self.crossings):
            ahead = sc - (s + self.front)          # front bumper to the line
            if ahead < 0:                          # on or past it
                continue
            shown = int(lights[light]) if lights is not None else LightState.GREEN
            if k in self.going or shown not in (LightState.RED, LightState.YELLOW):
                break                              # the first line ahead decides; green lets it on
            brake = self.comfort if shown == LightState.YELLOW else self.hard
            if v * v / (2.0 * brake) > ahead:      # cannot stop before the line any more: go on
                self.going.add(k)
                break
            cap = math.sqrt(2.0 * self.comfort * max(ahead - self.margin, 0.0))
            break
        return super().step(state, dt, speed_cap=cap, max_brake=self.hard)


def route_crossings(route, cum, stop_lines) -> list[tuple[float, int]]:
    """(arc length along the route, light index) of every stop line the route
    crosses in the line's direction, in route order. stop_lines: (a, b,
    direction, light index) in the library's frame."""
    out = []
    p, q = route[:-1], route[1:]
    d = q - p
    for a, b, direction, light in stop_lines:
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        e = b - a
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        ok = np.abs(den) > 1e-12
        w = a - p
        t = np.where(ok, (w[:, 0] * e[1] - w[:, 1] * e[0]) / np.where(ok, den, 1.0), -1.0)
        u = np.where(ok, (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / np.where(ok, den, 1.0), -1.0)
        # t in [0, 1) so a line through a route vertex counts once (the last segment keeps its end)
        t_ok = (t >= 0) & ((t < 1) | ((t <= 1) & (np.arange(len(t)) == len(t) - 1)))
        hit = np.nonzero(ok & t_ok & (u >= 0) & (u <= 1))[0]
        for i in hit:
            if float(d[i] @ np.asarray(direction, dtype=np.float64)) > 0:
                out.append((float(cum[i] + t[i] * np.linalg.norm(d[i])), int(light)))
    return sorted(out)
