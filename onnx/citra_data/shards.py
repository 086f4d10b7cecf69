"""Shard files: one npz per run (location, split, seed), holding the run's
tracks (only agents used by some segment), its traffic lights and its
segment index. Written byte-deterministically (fixed zip timestamps)."""
from __future__ import annotations

import io
import json
import zipfile

import numpy as np

from .tracks import RunTracks, SegmentIndex

SHARD_FORMAT = "citra-shard-1"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def save_npz_deterministic(path, arrays: dict) -> None:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arrays[name]), allow_pickle=False)
            zi = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = 0o644 << 16
            zf.writestr(zi, buf.getvalue())


def shard_arrays(run: RunTracks, seg: SegmentIndex, meta: dict) -> dict:
    """Subset the run to the agents used by segments and produce the arrays."""
    used = np.unique(seg.agents) if len(seg.agents) else np.zeros(0, np.int32)
    remap = np.full(run.num_agents, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    counts = np.diff(run.track_offsets)[used]
    rows = np.concatenate([np.arange(run.track_offsets[a], run.track_offsets[a + 1]) for a in used]) \
        if len(used) else np.zeros(0, np.int64)
    offs = np.zeros(len(used) + 1, dtype=np.int64)
    offs[1:] = np.cumsum(counts)
    meta = dict(meta)
    meta.update(format=SHARD_FORMAT, dt=run.dt, num_frames=run.num_frames, time0=run.time0,
                num_segments=len(seg), num_agents=int(len(used)))
    return {
        "meta": np.array(json.dumps(meta, sort_keys=True)),
        "agent_id": run.agent_ids[used].astype(str),
        "agent_class": run.agent_class[used],
        "agent_length": run.agent_length[used],
        "agent_width": run.agent_width[used],
        "agent_lr": run.agent_lr[used],
        "track_offsets": offs,
        "track_frame": run.track_frame[rows],
        "track_xy": run.track_xy[rows],
        "track_heading": run.track_heading[rows],
        "track_speed": run.track_speed[rows],
        "track_flag": run.track_flag[rows],
        "light_ids": np.asarray(run.light_ids).astype(str),
        "light_states": run.light_states.astype(np.int8),
        "light_pos": run.light_pos.astype(np.float32),
        "seg_start": seg.start, "seg_len": seg.length,
        "seg_ego": remap[seg.ego].astype(np.int32),
        "seg_agent_offsets": seg.agent_offsets,
        "seg_agents": remap[seg.agents].astype(np.int32),
    }


def write_shard(path, run: RunTracks, seg: SegmentIndex, meta: dict) -> dict:
    arrs = shard_arrays(run, seg, meta)
    save_npz_deterministic(path, arrs)
    return json.loads(str(arrs["meta"]))
