"""Data-card plots (matplotlib): speed, acceleration, yaw-rate and
agents-per-frame distributions, and a top-down sample per location type.
(The runtime's own birdview renderer comes with the training issue.)"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .conventions import CLASS_NAMES, wrap_angle
from .loader import Shard, list_shards


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def track_stats(root, split, max_shards=400):
    """Speeds, accelerations, yaw rates of every agent row in the split's shards."""
    sp, acc, yaw, cls = [], [], [], []
    for p in list_shards(split, root)[:max_shards]:
        with np.load(p, allow_pickle=False) as z:
            fr, v, h, off, c = z["track_frame"], z["track_speed"], z["track_heading"], z["track_offsets"], z["agent_class"]
            flag = z["track_flag"]
        same = np.ones(len(fr), bool)
        same[off[:-1]] = False
        ok = np.zeros(len(fr), bool)
        ok[1:] = same[1:] & (fr[1:] - fr[:-1] == 1) & (flag[1:] == 0) & (flag[:-1] == 0)
        sp.append(v)
        cls.append(np.repeat(c, np.diff(off)))
        acc.append(((v[1:] - v[:-1]) / 0.1)[ok[1:]])
        yaw.append((wrap_angle(h[1:].astype(float) - h[:-1]) / 0.1)[ok[1:]])
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    return cat(sp), cat(acc), cat(yaw), cat(cls).astype(int)


def agents_per_frame(root, split, max_segments=3000):
    out = []
    n = 0
    for p in list_shards(split, root):
        sh = Shard(p, root)
        step = max(1, len(sh) // 40)
        for i in range(0, len(sh), step):
            out.append(sh.segment(i).mask.sum(0))
            n += 1
        if n >= max_segments:
            break
    return np.concatenate(out) if out else np.zeros(0)


def distribution_plots(root, out_dir):
    plt = _mpl()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = {}
    data = {s: track_stats(root, s) for s in ("train", "val", "ood")}
    # speed
    fig, ax = plt.subplots(figsize=(6, 3.4))
    bins = np.linspace(0, 40, 81)
    for s, (v, a, y, c) in data.items():
        if len(v):
            ax.hist(v, bins=bins, density=True, histtype="step", lw=1.5,
                    label=f"{s} (n={len(v):,}, {100 * (v < 0.5).mean():.0f}% < 0.5 m/s)")
            stats[s] = {"speed_mean": float(v.mean()), "speed_p50": float(np.median(v)),
                        "stopped_frac": float((v < 0.5).mean()),
                        "acc_p1_p99": [float(np.percentile(a, 1)), float(np.percentile(a, 99))] if len(a) else None,
                        "yaw_rate_p1_p99": [float(np.percentile(y, 1)), float(np.percentile(y, 99))] if len(y) else None,
                        "class_frac": {CLASS_NAMES[k]: float((c == k).mean()) for k in range(5)}}
    ax.set_xlabel("speed [m/s]"); ax.set_ylabel("density (log)"); ax.set_yscale("log")
    ax.set_title("Agent speed (all agent-frames in shards)")
    ax.legend(); fig.tight_layout(); fig.savefig(out_dir / "speed.png", dpi=90); plt.close(fig)
    # acceleration and yaw rate
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.2))
    for s, (v, a, y, c) in data.items():
        if len(a):
            axs[0].hist(np.clip(a, -8, 8), bins=np.linspace(-8, 8, 81), density=True, histtype="step", lw=1.5, label=s)
            axs[1].hist(np.clip(y, -1.5, 1.5), bins=np.linspace(-1.5, 1.5, 81), density=True, histtype="step", lw=1.5, label=s)
    axs[0].set_xlabel("acceleration dv/dt [m/s²] (clipped ±8)"); axs[0].set_yscale("log")
    axs[1].set_xlabel("yaw rate [rad/s] (clipped ±1.5)"); axs[1].set_yscale("log")
    for ax in axs:
        ax.legend()
    fig.tight_layout(); fig.savefig(out_dir / "accel_yawrate.png", dpi=90); plt.close(fig)
    # agents per frame
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for s in ("train", "val", "ood"):
        n = agents_per_frame(root, s)
        if len(n):
            ax.hist(n, bins=np.arange(0, 66) - 0.5, density=True, histtype="step", lw=1.5, label=f"{s} (mean {n.mean():.1f})")
            stats.setdefault(s, {})["agents_per_frame_mean"] = float(n.mean())
    ax.set_xlabel("agents per frame in a segment (radius 50 m, max 64)"); ax.set_ylabel("density"); ax.legend()
    fig.tight_layout(); fig.savefig(out_dir / "agents_per_frame.png", dpi=90); plt.close(fig)
    return stats


# ------------------------------------------------------------- birdview sample

def lane_polygons(net_path, bbox=None):
    polys = []
    for ev, el in ET.iterparse(str(net_path), events=("end",)):
        if el.tag == "lane":
            shp = el.get("shape")
            if not shp:
                continue
            pts = np.array([[float(v) for v in p.split(",")[:2]] for p in shp.split()])
            if bbox is not None and (pts[:, 0].max() < bbox[0] or pts[:, 0].min() > bbox[2] or
                                     pts[:, 1].max() < bbox[1] or pts[:, 1].min() > bbox[3]):
                continue
            allow, disallow = el.get("allow") or "", el.get("disallow") or ""
            if ("pedestrian" in allow.split() and "passenger" not in allow.split()) or allow in ("bicycle", "rail"):
                continue
            w = float(el.get("width", 3.2))
            for a, b in zip(pts[:-1], pts[1:]):
                d = b - a
                n = np.hypot(*d)
                if n < 1e-6:
                    continue
                nv = np.array([-d[1], d[0]]) / n * w / 2
                polys.append([a + nv, b + nv, b - nv, a - nv])
        elif el.tag in ("edge", "junction"):
            el.clear()
    return polys


CLASS_COLORS = ["tab:blue", "tab:cyan", "tab:brown", "tab:purple", "tab:olive"]
LIGHT_COLORS = {0: "grey", 1: "red", 2: "gold", 3: "limegreen"}


def draw_segment(ax, root, seg, frame=0, view=45.0):
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Polygon
    ex, ey = seg.states[0, frame, :2]
    bbox = (ex - view, ey - view, ex + view, ey + view)
    polys = lane_polygons(Path(root) / seg.map_path, bbox)
    ax.add_collection(PolyCollection(polys, facecolor="0.82", edgecolor="0.82", lw=0.3))
    for n in range(seg.num_agents):
        if not seg.mask[n, frame]:
            continue
        x, y, h, _ = seg.states[n, frame]
        L, W = seg.length[n], seg.width[n]
        c, s = math.cos(h), math.sin(h)
        pts = [(x + c * L / 2 - s * W / 2, y + s * L / 2 + c * W / 2), (x - c * L / 2 - s * W / 2, y - s * L / 2 + c * W / 2),
               (x - c * L / 2 + s * W / 2, y - s * L / 2 - c * W / 2), (x + c * L / 2 + s * W / 2, y + s * L / 2 - c * W / 2)]
        col = "red" if n == 0 else CLASS_COLORS[int(seg.agent_class[n])]
        ax.add_patch(Polygon(pts, closed=True, facecolor=col, edgecolor="k", lw=0.5, zorder=3))
        tip = (x + c * L / 2, y + s * L / 2)
        ax.plot([x, tip[0]], [y, tip[1]], color="k", lw=0.6, zorder=4)
        # past/future of the agent over the segment
        m = seg.mask[n]
        ax.plot(seg.states[n, m, 0], seg.states[n, m, 1], color=col, lw=0.6, alpha=0.6, zorder=2)
    for k, (lx, ly, lh) in enumerate(seg.light_pos):
        if bbox[0] <= lx <= bbox[2] and bbox[1] <= ly <= bbox[3]:
            ax.plot(lx, ly, "s", ms=3, color=LIGHT_COLORS[int(seg.light_states[frame, k])], zorder=5)
    ax.set_xlim(bbox[0], bbox[2]); ax.set_ylim(bbox[1], bbox[3]); ax.set_aspect("equal")
    ax.set_xticks([]); ax.set_yticks([])


def birdview_samples(root, out_dir, manifest):
    plt = _mpl()
    out_dir = Path(out_dir)
    cats = {}
    for name, info in sorted(manifest["locations"].items()):
        if info.get("ok"):
            cats.setdefault(info["category"], []).append(name)
    picks = {"sumo_osm": "sumo_ingolstadt", "sumo_example": "sumo_rilsa1", "generated": "gen_roundabout_r28_4arm_2lane",
             "commonroad": "inD_DEU_AachenFrankenburg-1", "carla": "carla_Town03"}
    fig, axs = plt.subplots(1, len(cats), figsize=(3.3 * len(cats), 3.6))
    axs = np.atleast_1d(axs)
    for ax, (cat, names) in zip(axs, sorted(cats.items())):
        name = picks.get(cat) if picks.get(cat) in names else names[0]
        split = "ood" if manifest["locations"][name]["role"] == "ood" else "train"
        shards = list_shards(split, root, [name])
        if not shards:
            continue
        sh = Shard(shards[0], root)
        best = max(range(0, len(sh), max(1, len(sh) // 30)), key=lambda i: sh.segment(i).mask[:, 0].sum())
        seg = sh.segment(best)
        draw_segment(ax, root, seg)
        ax.set_title(f"{cat}\n{name}", fontsize=8)
    fig.tight_layout(); fig.subplots_adjust(top=0.86); fig.savefig(out_dir / "birdview_samples.png", dpi=90); plt.close(fig)


def make_all(root, out_dir):
    root = Path(root)
    manifest = json.loads((root / "manifest.json").read_text())
    stats = distribution_plots(root, out_dir)
    birdview_samples(root, out_dir, manifest)
    (Path(out_dir) / "stats.json").write_text(json.dumps(stats, indent=1, sort_keys=True))
    return stats
