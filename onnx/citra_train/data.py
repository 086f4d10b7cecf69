"""Segments from onnx/citra_data's shards, and the per-batch render scenes.

`SegmentPool` keeps a split's shards in memory and samples segments at
random. `SceneBatch` builds one render-only libcitra scene per segment with
every agent as a host agent, and renders the ego's birdview at each frame
with the other agents replayed from the data (classmates forcing) and the
ego wherever the rollout put it.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ONNX_DIR = Path(__file__).resolve().parents[1]
if str(ONNX_DIR) not in sys.path:
    sys.path.insert(0, str(ONNX_DIR))

from citra_data.loader import DEFAULT_ROOT, Shard, list_shards, load_manifest  # noqa: E402

from .conditions import ahead_in_lane  # noqa: E402
from .render import CHANNELS, PARK_X, PARK_Y, CitraError, MapCache, RenderScene  # noqa: E402


class SegmentPool:
    def __init__(self, split, root=None, locations=None, max_shards=None, seed=0, maps: MapCache | None = None,
                 log=print):
        self.root = Path(root or DEFAULT_ROOT)
        paths = list_shards(split, self.root, locations)
        if max_shards is not None:
            rng = np.random.default_rng(seed)
            paths = [paths[i] for i in sorted(rng.permutation(len(paths))[:max_shards])]
        self.maps = maps or MapCache(self.root)
        self.shards, self.index, self.skipped = [], [], {}
        for p in paths:
            sh = Shard(p, self.root)
            try:
                self.maps.get(sh.meta["map"])
            except CitraError as e:          # a map the library cannot load: leave the location out
                self.skipped[sh.meta["location"]] = str(e)
                continue
            k = len(self.shards)
            self.shards.append(sh)
            self.index.extend((k, i) for i in range(len(sh)))
        for loc, msg in self.skipped.items():
            log(f"[data] {split}: skipping location {loc}: {msg}")
        if not self.index:
            raise RuntimeError(f"no usable segments in split {split!r} under {self.root}")
        self.split = split
        self.source = np.zeros(len(self.index), dtype=np.int8)   # 0: this root, 1: the supplement
        self.supplement_share = 0.0
        self._p = None

    def add_supplement(self, root, share: float, log=print) -> int:
        """Mix in the same split of another build (a supplement such as the
        stopped-car one, `make_dataset.py --stops`): `share` of every draw
        comes from it, whatever the two sizes. Its segments name their maps by
        absolute path, so one MapCache serves both. Returns its segment count."""
        if not 0.0 < share < 1.0:
            raise ValueError(f"supplement share must be in (0, 1), got {share}")
        root = Path(root).resolve()
        before = len(self.index)
        for p in list_shards(self.split, root):
            sh = Shard(p, root)
            sh.meta["map"] = str(root / sh.meta["map"])
            try:
                self.maps.get(sh.meta["map"])
            except CitraError as e:
                log(f"[data] supplement {self.split}: skipping location {sh.meta['location']}: {e}")
                continue
            k = len(self.shards)
            self.shards.append(sh)
            self.index.extend((k, i) for i in range(len(sh)))
        added = len(self.index) - before
        if added == 0:
            raise RuntimeError(f"no usable segments in split {self.split!r} under {root}")
        self.source = np.concatenate([self.source, np.ones(added, dtype=np.int8)])
        self.supplement_share = float(share)
        self._p = self._mixed(np.ones(len(self.index)))
        return added

    def _mixed(self, p):
        """Per-segment draw probabilities from relative weights p: each
        source's weights normalised to its share."""
        if self.supplement_share <= 0.0:
            return None if np.all(p == 1.0) else p / p.sum()
        out = np.zeros(len(p))
        for src, share in ((0, 1.0 - self.supplement_share), (1, self.supplement_share)):
            m = self.source == src
            out[m] = p[m] / p[m].sum() * share
        return out

    def __len__(self):
        return len(self.index)

    def locations(self):
        return sorted({sh.meta["location"] for sh in self.shards})

    def get(self, j):
        k, i = self.index[j]
        return self.shards[k].segment(i)

    def ego_max_speed(self, j, T=40) -> float:
        """The ego's top speed over the first T frames of segment j, read
        from the shard's arrays without building the segment."""
        k, i = self.index[j]
        sh = self.shards[k]
        a = sh.a
        t0 = int(a["seg_start"][i])
        st, fr = sh.track(int(a["seg_ego"][i]))
        lo, hi = np.searchsorted(fr, [t0, t0 + min(T, int(a["seg_len"][i]))])
        return float(st[lo:hi, 3].max()) if hi > lo else 0.0

    def ego_turns(self, j, T=80, min_turn=0.5) -> bool:
        """Whether segment j's ego heads more than `min_turn` rad away from
        where it started (net, wrapped; last frame of its first T against the
        first): a turn at a junction or a sharp bend. Such segments left the
        road twice as often as the others in distribution (13 of 55 against
        12 of 95, onnx/eval/diagnosis/README.md) and are ~a third of them."""
        k, i = self.index[j]
        sh = self.shards[k]
        a = sh.a
        t0 = int(a["seg_start"][i])
        st, fr = sh.track(int(a["seg_ego"][i]))
        lo, hi = np.searchsorted(fr, [t0, t0 + min(T, int(a["seg_len"][i]))])
        if hi - lo < 2:
            return False
        return bool(abs(np.angle(np.exp(1j * (st[hi - 1, 2] - st[lo, 2])))) > min_turn)

    def approaches_red(self, j, T=40, horizon=30.0, lateral=1.8, v_min=2.0) -> bool:
        """Whether segment j's ego drives (> v_min m/s) toward a red light
        within its first T/2 frames: a stop line of the ego's direction
        (within 45 deg) 1-horizon m ahead and within `lateral` m of its
        heading line, showing red. Only ~2% of the training segments do
        (most egos at a red light already stand in the queue), so the
        model sees little of the braking it must do at a red light."""
        k, i = self.index[j]
        sh = self.shards[k]
        a = sh.a
        lp = a["light_pos"]
        if len(lp) == 0:
            return False
        t0 = int(a["seg_start"][i])
        st, fr = sh.track(int(a["seg_ego"][i]))
        lo, hi = np.searchsorted(fr, [t0, t0 + min(T, int(a["seg_len"][i])) // 2])
        st, f = st[lo:hi], fr[lo:hi]
        st, f = st[st[:, 3] > v_min], f[st[:, 3] > v_min]
        if len(f) == 0:
            return False
        x, y, h = st[:, 0:1], st[:, 1:2], st[:, 2:3]                  # [F, 1] against lights [L]
        red = a["light_states"][f.astype(np.int64)] == 1                 # [F, L]
        return bool(np.any(ahead_in_lane(x, y, h, lp[:, 0], lp[:, 1], lp[:, 2], horizon, lateral, np.pi / 4) & red))

    def approaches_queue(self, j, T=40, horizon=25.0, lateral=1.8, v_min=2.0, v_stopped=0.5,
                         same_way=np.pi / 6) -> bool:
        """Whether segment j's ego drives (> v_min m/s) toward a standing car
        within its first T/2 frames: another agent of the segment below
        v_stopped m/s, 1-horizon m ahead, within `lateral` m of the ego's
        heading line and heading the same way (within `same_way`): the end
        of a queue, where a host's target speed says go and the car ahead
        says stop (the SUMO gate's followers ran into cars that had stopped
        at red lights)."""
        k, i = self.index[j]
        sh = self.shards[k]
        a = sh.a
        t0 = int(a["seg_start"][i])
        n = min(T, int(a["seg_len"][i])) // 2
        ego = int(a["seg_ego"][i])
        st, fr = sh.track(ego)
        lo, hi = np.searchsorted(fr, [t0, t0 + n])
        st, fr = st[lo:hi], fr[lo:hi]
        moving = st[:, 3] > v_min
        st, fr = st[moving], fr[moving]
        if len(fr) == 0:
            return False
        members = a["seg_agents"][a["seg_agent_offsets"][i]:a["seg_agent_offsets"][i + 1]]
        for ag in members:
            if int(ag) == ego:
                continue
            ost, ofr = sh.track(int(ag))
            both, ie, io = np.intersect1d(fr, ofr, return_indices=True)
            if len(both) == 0:
                continue
            e, o = st[ie], ost[io]
            ahead = ahead_in_lane(e[:, 0], e[:, 1], e[:, 2], o[:, 0], o[:, 1], o[:, 2], horizon, lateral, same_way)
            if np.any((o[:, 3] < v_stopped) & ahead):
                return True
        return False

    def stops_unexplained(self, j, T=80, v_min=2.0, v_rest=0.3, red_reach=8.0, car_reach=12.0, lateral=1.8) -> bool:
        """Whether segment j's ego drives (> v_min m/s) and then comes to rest
        (< v_rest) within its first T frames with neither a red stop line
        (`red_reach` m) nor a car heading its way (`car_reach` m) ahead in its
        lane at the frame it stops: it yields (at a junction, to a crossing
        car, before a lane change). 2.1% of the training segments; the shipped model
        drives on through two thirds of them (the stopping diagnosis in the
        model card), where it stops for red and for a queue."""
        k, i = self.index[j]
        sh = self.shards[k]
        a = sh.a
        t0 = int(a["seg_start"][i])
        ego = int(a["seg_ego"][i])
        st, fr = sh.track(ego)
        lo, hi = np.searchsorted(fr, [t0, t0 + min(T, int(a["seg_len"][i]))])
        st, fr = st[lo:hi], fr[lo:hi]
        fast = np.nonzero(st[:, 3] > v_min)[0]
        if len(fast) == 0:
            return False
        rest = np.nonzero(st[fast[0]:, 3] < v_rest)[0]
        if len(rest) == 0:
            return False
        r = fast[0] + rest[0]
        x, y, h, f = st[r, 0], st[r, 1], st[r, 2], int(fr[r])
        lp = a["light_pos"]
        if len(lp):
            red = a["light_states"][f] == 1
            if np.any(ahead_in_lane(x, y, h, lp[:, 0], lp[:, 1], lp[:, 2], red_reach, lateral, np.pi / 4) & red):
                return False
        for ag in a["seg_agents"][a["seg_agent_offsets"][i]:a["seg_agent_offsets"][i + 1]]:
            if int(ag) == ego:
                continue
            ost, ofr = sh.track(int(ag))
            at = np.searchsorted(ofr, f)
            if at < len(ofr) and ofr[at] == f and ahead_in_lane(x, y, h, ost[at, 0], ost[at, 1], ost[at, 2],
                                                                 car_reach, lateral, np.pi / 3):
                return False
        return True

    def set_sampling_weights(self, standing: float = 1.0, red_approach: float = 1.0,
                             v_standing: float = 0.5, queue_approach: float = 1.0, turn: float = 1.0,
                             unexplained_stop: float = 1.0) -> dict:
        """Relative sampling weights (1: uniform) of segments whose ego
        never exceeds v_standing m/s (a quarter of the training segments:
        at w < 1 more of each batch drives), of segments whose ego drives
        toward a red light (`approaches_red`; w > 1 shows more braking for
        red) and of segments whose ego drives toward a standing car
        (`approaches_queue`), of segments whose ego turns (`ego_turns`;
        w > 1 shows more of where it leaves the road), and of segments whose
        ego stops with no red light or car ahead (`stops_unexplained`: it
        yields). Returns the fraction of each kind."""
        n = len(self.index)
        p = np.ones(n)
        out = {}
        if standing != 1.0:
            is_standing = np.array([self.ego_max_speed(j) < v_standing for j in range(n)])
            p[is_standing] *= standing
            out["standing"] = float(is_standing.mean())
        if red_approach != 1.0:
            is_red = np.array([self.approaches_red(j) for j in range(n)])
            p[is_red] *= red_approach
            out["red_approach"] = float(is_red.mean())
        if queue_approach != 1.0:
            is_queue = np.array([self.approaches_queue(j) for j in range(n)])
            p[is_queue] *= queue_approach
            out["queue_approach"] = float(is_queue.mean())
        if turn != 1.0:
            is_turn = np.array([self.ego_turns(j) for j in range(n)])
            p[is_turn] *= turn
            out["turn"] = float(is_turn.mean())
        if unexplained_stop != 1.0:
            is_yield = np.array([self.stops_unexplained(j) for j in range(n)])
            p[is_yield] *= unexplained_stop
            out["unexplained_stop"] = float(is_yield.mean())
        self._p = self._mixed(p)
        return out

    def sample(self, rng, n):
        if self._p is not None:
            return [self.get(int(j)) for j in rng.choice(len(self.index), n, p=self._p)]
        return [self.get(int(j)) for j in rng.integers(0, len(self.index), n)]

    def fixed(self, n, seed=123):
        rng = np.random.default_rng(seed)
        idx = rng.permutation(len(self.index))[:n]
        return [self.get(int(j)) for j in idx]


def dataset_version(root=None) -> str:
    m = load_manifest(root)
    return str(m.get("dataset", "unknown"))


class SceneBatch:
    """One render-only scene per segment; frame-by-frame birdviews of the egos."""

    def __init__(self, segs, maps: MapCache, T=None):
        self.segs = segs
        self.T = T or min(s.states.shape[1] for s in segs)
        self.scenes, self.ids, self.lightmaps, self.frames = [], [], [], []
        for s in segs:
            m = maps.get(s.map_path)
            sc = RenderScene(m, channels=getattr(maps, "channels", None) or CHANNELS)
            frames = self._frame_states(s)
            ids = sc.add_agents(s.length, s.width, s.lr, frames[0])
            self.scenes.append(sc)
            self.ids.append(ids)
            self.frames.append(frames)
            self.lightmaps.append(m.light_mapping(s.light_ids))
        self.shape = (len(segs),) + self.scenes[0].shape
        self._lights_t = [-1] * len(segs)

    @staticmethod
    def _frame_states(s):
        """[frames, agents, 4] states as the scene is given them, made once
        per batch instead of at every render: agents absent from a frame
        parked far away, speeds clipped into [0, 200] (RenderScene.set_states'
        range)."""
        st = np.ascontiguousarray(s.states.transpose(1, 0, 2), dtype=np.float64).copy()
        st[~s.mask.T] = (PARK_X, PARK_Y, 0.0, 0.0)
        st[:, :, 3] = np.clip(st[:, :, 3], 0.0, 200.0)
        return st

    def ego_gt(self):
        """[B, T, 4] ground-truth ego states."""
        return np.stack([s.states[s.ego_index, :self.T] for s in self.segs])

    def ego_dims(self):
        """[B, 2] ego length and width (m)."""
        return np.array([(s.length[s.ego_index], s.width[s.ego_index]) for s in self.segs], dtype=np.float64)

    def lr(self):
        return np.array([s.lr[s.ego_index] for s in self.segs], dtype=np.float64)

    def set_waypoint(self, b, point):
        s = self.segs[b]
        self.scenes[b].set_waypoint(self.ids[b][s.ego_index], point)

    def render(self, t, ego_states):
        """Birdviews [B, C, H, W] at frame t with the egos at `ego_states` [B, 4].

        Returns a NEW array at every call. The rollout wraps it with
        torch.from_numpy and autograd keeps that tensor for conv1's weight
        gradient until backward: a buffer reused between steps would be
        overwritten by the next render, and conv1 would learn from the last
        birdview only (the defect of the driving-quality issue;
        onnx/tests/test_train_rollout.py::test_conv1_gradient_sees_every_step).
        """
        bv = np.empty(self.shape, dtype=np.float32)
        for b, (s, sc, ids) in enumerate(zip(self.segs, self.scenes, self.ids)):
            st = self.frames[b][t].copy()
            e = np.asarray(ego_states[b], dtype=np.float64)
            st[s.ego_index] = (e[0], e[1], e[2], min(max(0.0, float(e[3])), 200.0))
            sc.scene.set_agent_states(ids, st)
            lm = self.lightmaps[b]
            if len(lm) and self._lights_t[b] != t:
                ls = s.light_states[t]
                sc.set_lights(np.where(lm >= 0, ls[np.maximum(lm, 0)] if ls.size else 0, 0))
                self._lights_t[b] = t
            sc.render(ids[s.ego_index:s.ego_index + 1], out=bv[b:b + 1])
        return bv
