"""Reading shards: `iter_segments(split)` yields Segment objects.

Layout: <root>/<split>/<location>/<run>.npz, <root>/maps/<location>.net.xml
(or .osm), <root>/manifest.json. The default root is $CITRA_DATA or
onnx/datasets/v2.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

DEFAULT_ROOT = Path(os.environ.get("CITRA_DATA", Path(__file__).resolve().parents[1] / "datasets" / "v2"))


@dataclass
class Segment:
    location: str
    map_path: str               # relative to the dataset root
    split: str
    shard: str                  # shard path relative to the dataset root
    index: int                  # segment index in the shard
    light_ids: np.ndarray       # [L] str "{tlLogicId}:{linkIndex}"
    light_pos: np.ndarray       # [L, 3] stop line x, y, heading
    frames: np.ndarray          # [T] int32 frame numbers in the run (10 Hz)
    agent_ids: np.ndarray       # [N] str
    states: np.ndarray          # [N, T, 4] float64 x, y, heading, speed (0 where invalid)
    mask: np.ndarray            # [N, T] bool
    length: np.ndarray          # [N] float32
    width: np.ndarray           # [N] float32
    lr: np.ndarray              # [N] float32 box centre -> rear axle
    agent_class: np.ndarray     # [N] int8 (0 car, 1 van, 2 truck, 3 bus, 4 motorcycle)
    light_states: np.ndarray    # [T, L] int8 (0 off, 1 red, 2 yellow, 3 green)
    ego_index: int              # index of the ego in the agent axis (always 0)
    ego_track_states: np.ndarray  # [K, 4] the ego's whole track in the run
    ego_track_frames: np.ndarray  # [K] int32
    ego_track_flags: np.ndarray   # [K] uint8 quality flags (1 jump, 2 collision, 4 gap); 0 inside the segment
    run_light_states: np.ndarray  # [F, L] light states over the whole run (for past-the-end lookups)

    @property
    def num_agents(self) -> int:
        return self.states.shape[0]


class Shard:
    def __init__(self, path, root=None):
        self.path = Path(path)
        self.root = Path(root) if root is not None else self.path.parents[2]
        with np.load(self.path, allow_pickle=False) as z:
            self.a = {k: z[k] for k in z.files}
        self.meta = json.loads(str(self.a["meta"]))

    def __len__(self):
        return int(len(self.a["seg_start"]))

    def track(self, agent: int):
        a = self.a
        s, e = a["track_offsets"][agent], a["track_offsets"][agent + 1]
        st = np.concatenate([a["track_xy"][s:e], a["track_heading"][s:e, None],
                             a["track_speed"][s:e, None]], 1)
        return st, a["track_frame"][s:e]

    def segment(self, i: int) -> Segment:
        a = self.a
        t0, T = int(a["seg_start"][i]), int(a["seg_len"][i])
        members = a["seg_agents"][a["seg_agent_offsets"][i]:a["seg_agent_offsets"][i + 1]]
        N = len(members)
        states = np.zeros((N, T, 4))
        mask = np.zeros((N, T), dtype=bool)
        for n, ag in enumerate(members):
            st, fr = self.track(int(ag))
            lo, hi = np.searchsorted(fr, [t0, t0 + T])
            states[n, fr[lo:hi] - t0] = st[lo:hi]
            mask[n, fr[lo:hi] - t0] = True
        ego = int(a["seg_ego"][i])
        est, efr = self.track(ego)
        s0, s1 = a["track_offsets"][ego], a["track_offsets"][ego + 1]
        return Segment(
            location=self.meta["location"], map_path=self.meta["map"], split=self.meta["split"],
            shard=str(self.path.relative_to(self.root)) if self.path.is_relative_to(self.root) else str(self.path),
            index=i, light_ids=a["light_ids"], light_pos=a["light_pos"],
            frames=np.arange(t0, t0 + T, dtype=np.int32), agent_ids=a["agent_id"][members],
            states=states, mask=mask, length=a["agent_length"][members], width=a["agent_width"][members],
            lr=a["agent_lr"][members], agent_class=a["agent_class"][members],
            light_states=a["light_states"][t0:t0 + T], ego_index=0,
            ego_track_states=est, ego_track_frames=efr, ego_track_flags=a["track_flag"][s0:s1],
            run_light_states=a["light_states"])

    def __iter__(self):
        for i in range(len(self)):
            yield self.segment(i)


def list_shards(split: str, root=None, locations=None) -> list[Path]:
    root = Path(root or DEFAULT_ROOT)
    out = sorted((root / split).glob("*/*.npz"))
    if locations is not None:
        out = [p for p in out if p.parent.name in set(locations)]
    return out


def iter_segments(split: str, root=None, locations=None, shuffle_seed=None) -> Iterator[Segment]:
    """Yield every segment of a split ("train", "val", "ood"), shard by shard
    (optionally in a seeded random shard and segment order)."""
    root = Path(root or DEFAULT_ROOT)
    shards = list_shards(split, root, locations)
    rng = np.random.default_rng(shuffle_seed) if shuffle_seed is not None else None
    if rng is not None:
        shards = [shards[i] for i in rng.permutation(len(shards))]
    for p in shards:
        sh = Shard(p, root)
        idx = range(len(sh)) if rng is None else rng.permutation(len(sh))
        for i in idx:
            yield sh.segment(int(i))


def load_manifest(root=None) -> dict:
    root = Path(root or DEFAULT_ROOT)
    return json.loads((root / "manifest.json").read_text())


# Manifest fields that time the generation (wall-clock seconds, worker count):
# they differ each time the same data is regenerated, so they are not part of
# what identifies a dataset.
MANIFEST_TIMING_KEYS = frozenset({"seconds", "sim_seconds", "generation_seconds", "simulation_phase_seconds",
                                  "processes"})


def _without_timing(x):
    if isinstance(x, dict):
        return {k: _without_timing(v) for k, v in x.items() if k not in MANIFEST_TIMING_KEYS}
    if isinstance(x, list):
        return [_without_timing(v) for v in x]
    return x


def manifest_content_hash(root=None) -> str:
    """16 hex digits identifying a dataset by its manifest's content (every
    location, run, seed, row and segment count), not by how long it took to
    make: the same data regenerated on another machine hashes the same.
    Training records it, exported models carry it, the gate reports it;
    "none" without a manifest."""
    p = Path(root or DEFAULT_ROOT) / "manifest.json"
    if not p.exists():
        return "none"
    content = _without_timing(json.loads(p.read_text()))
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]
