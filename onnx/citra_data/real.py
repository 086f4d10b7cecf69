"""Loaders for real drone datasets, producing the same RunTracks / shards as
the simulation.

* INTERACTION: recorded_trackfiles/<scene>/vehicle_tracks_NNN.csv
  (track_id, frame_id, timestamp_ms, agent_type, x, y, vx, vy, psi_rad,
  length, width; 10 Hz) plus a Lanelet2 map maps/<scene>.osm.
* levelXData format (highD, inD, rounD, exiD, uniD): NN_tracks.csv,
  NN_tracksMeta.csv, NN_recordingMeta.csv (25 Hz), resampled to 10 Hz.
  inD-style files have xCenter/yCenter/heading (deg, CCW, y up); highD-style
  files have x/y of the upper-left bounding-box corner in an image-aligned
  frame (y down): those are converted to centre, y up, heading from velocity.
Pedestrians and bicycles are skipped (the model drives vehicles).
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np

from .conventions import BUS, CAR, DT, MOTORCYCLE, TRUCK, VAN, default_lr, wrap_angle
from .shards import write_shard
from .tracks import RunTracks, build_run, cut_segments, flag_jumps

CLASS_MAP = {"car": CAR, "van": VAN, "truck": TRUCK, "truck_bus": TRUCK, "trailer": TRUCK, "bus": BUS,
             "motorcycle": MOTORCYCLE, "motorbike": MOTORCYCLE}
SKIP = {"pedestrian", "pedestrian/bicycle", "bicycle", "bike", "cyclist"}


def _read_csv(path):
    import pandas as pd
    return pd.read_csv(path)


def _cls(name) -> int | None:
    n = str(name).strip().lower()
    if n in SKIP:
        return None
    return CLASS_MAP.get(n, CAR)


def load_interaction_csv(path) -> RunTracks:
    """One INTERACTION vehicle_tracks_*.csv -> RunTracks at 10 Hz (frames from 0)."""
    df = _read_csv(path)
    cls = df["agent_type"].map(_cls)
    df = df[cls.notna()].copy()
    df["cls"] = cls[cls.notna()].astype(int)
    f0 = int(df["frame_id"].min()) if len(df) else 0
    frame = df["frame_id"].to_numpy(np.int64) - f0
    key = df["track_id"].astype(str).to_numpy()
    info = {}
    for tid, g in df.groupby(df["track_id"].astype(str), sort=True):
        c = int(g["cls"].iloc[0])
        L, W = float(g["length"].median()), float(g["width"].median())
        info[tid] = (c, L, W, float(default_lr(L, c)))
    speed = np.hypot(df["vx"].to_numpy(float), df["vy"].to_numpy(float))
    heading = wrap_angle(df["psi_rad"].to_numpy(float))
    run = build_run(key, frame, df["x"].to_numpy(float), df["y"].to_numpy(float), heading, speed, info,
                    time0=f0 * DT)
    flag_jumps(run)
    return run


def _resample_track(t, x, y, h, v, dt=DT):
    """Linear resampling of one track to the 10 Hz grid; returns frames (global
    k with k*dt in [t0, t1]) and values."""
    k0, k1 = math.ceil(t[0] / dt - 1e-9), math.floor(t[-1] / dt + 1e-9)
    if k1 < k0:
        return None
    tk = np.arange(k0, k1 + 1) * dt
    hu = np.unwrap(h)
    return (np.arange(k0, k1 + 1), np.interp(tk, t, x), np.interp(tk, t, y),
            wrap_angle(np.interp(tk, t, hu)), np.interp(tk, t, v))


def load_levelx_recording(tracks_csv, tracks_meta_csv, recording_meta_csv) -> RunTracks:
    """One highD/inD/rounD/exiD/uniD recording -> RunTracks at 10 Hz."""
    tr = _read_csv(tracks_csv)
    meta = _read_csv(tracks_meta_csv)
    rec = _read_csv(recording_meta_csv)
    rate = float(rec["frameRate"].iloc[0])
    id_col = "trackId" if "trackId" in tr.columns else "id"
    mid_col = "trackId" if "trackId" in meta.columns else "id"
    highd = "xCenter" not in tr.columns
    classes = {str(r[mid_col]): r["class"] for _, r in meta.iterrows()}
    keys, frames, xs, ys, hs, vs = [], [], [], [], [], []
    info = {}
    for tid, g in tr.groupby(tr[id_col].astype(str), sort=True):
        c = _cls(classes.get(tid, "car"))
        if c is None:
            continue
        g = g.sort_values("frame")
        t = g["frame"].to_numpy(float) / rate
        vx, vy = g["xVelocity"].to_numpy(float), g["yVelocity"].to_numpy(float)
        if highd:
            # x, y: upper-left corner, image frame (y down); width = extent along x (length), height = across
            L, W = float(g["width"].median()), float(g["height"].median())
            x = g["x"].to_numpy(float) + g["width"].to_numpy(float) / 2
            y = -(g["y"].to_numpy(float) + g["height"].to_numpy(float) / 2)
            vy = -vy
            h = np.arctan2(vy, vx)
        else:
            L, W = float(g["length"].median()), float(g["width"].median())
            x, y = g["xCenter"].to_numpy(float), g["yCenter"].to_numpy(float)
            h = np.radians(g["heading"].to_numpy(float))
        v = np.hypot(vx, vy)
        r = _resample_track(t, x, y, h, v)
        if r is None:
            continue
        k, x2, y2, h2, v2 = r
        keys.append(np.full(len(k), tid))
        frames.append(k); xs.append(x2); ys.append(y2); hs.append(h2); vs.append(v2)
        info[tid] = (c, L, W, float(default_lr(L, c)))
    if not keys:
        raise ValueError(f"no vehicle tracks in {tracks_csv}")
    frame = np.concatenate(frames)
    f0 = int(frame.min())
    run = build_run(np.concatenate(keys), frame - f0, np.concatenate(xs), np.concatenate(ys),
                    np.concatenate(hs), np.concatenate(vs), info, time0=f0 * DT)
    flag_jumps(run)
    return run


def find_interaction_files(root) -> list[Path]:
    return sorted(Path(root).rglob("vehicle_tracks_*.csv"))


def find_levelx_recordings(root) -> list[tuple[Path, Path, Path]]:
    out = []
    for t in sorted(Path(root).rglob("*tracks.csv")):
        if t.name.endswith("tracksMeta.csv"):
            continue
        pre = t.name[: -len("tracks.csv")]
        m, r = t.with_name(pre + "tracksMeta.csv"), t.with_name(pre + "recordingMeta.csv")
        if m.exists() and r.exists():
            out.append((t, m, r))
    return out


def make_real_dataset(fmt: str, input_dir, out_root, location: str, map_file=None, val_every: int = 5,
                      seg_len: int = 40, eval_len: int = 80, stride: int = 10, egos: int = 4, seed: int = 0) -> dict:
    """Convert a directory of recordings into train/val shards (every
    `val_every`-th recording goes to val with `eval_len`-frame segments)."""
    out_root = Path(out_root)
    (out_root / "maps").mkdir(parents=True, exist_ok=True)
    map_rel = None
    if map_file:
        map_rel = f"maps/{location}{''.join(Path(map_file).suffixes[-1:]) or '.osm'}"
        if str(map_file).endswith(".net.xml"):
            map_rel = f"maps/{location}.net.xml"
        shutil.copyfile(map_file, out_root / map_rel)
    if fmt == "interaction":
        items = [(p,) for p in find_interaction_files(input_dir)]
        loader = load_interaction_csv
    elif fmt == "levelx":
        items = find_levelx_recordings(input_dir)
        loader = load_levelx_recording
    else:
        raise ValueError(fmt)
    if not items:
        raise FileNotFoundError(f"no {fmt} recordings under {input_dir}")
    summary = {"format": fmt, "location": location, "map": map_rel, "recordings": [], "segments": {}, "drops": {}}
    rng = np.random.default_rng(seed)
    for k, it in enumerate(items):
        split = "val" if val_every and (k % val_every == val_every - 1) else "train"
        run = loader(*it)
        L = eval_len if split == "val" else seg_len
        seg, drops = cut_segments(run, L, stride if split == "train" else L // 2, egos, rng=rng)
        rel = Path(split) / location / f"rec{k:03d}.npz"
        (out_root / rel).parent.mkdir(parents=True, exist_ok=True)
        if len(seg):
            write_shard(out_root / rel, run, seg, {"location": location, "split": split, "run": k, "seed": seed,
                                                   "source": f"{fmt}:{Path(it[0]).name}", "map": map_rel or "",
                                                   "category": "real", "segment_frames": L})
        summary["recordings"].append({"file": str(it[0]), "split": split, "segments": len(seg), "drops": drops})
        summary["segments"][split] = summary["segments"].get(split, 0) + len(seg)
        for a, b in drops.items():
            summary["drops"][a] = summary["drops"].get(a, 0) + b
    (out_root / "manifest.json").write_text(json.dumps(summary, indent=1, sort_keys=True))
    return summary
