"""Figures: the speed distribution of the data against the model's rollouts
(the paper's speed figure), top-down rollouts rendered by the library
(citra_scene_render_topdown) as PNG / animated GIF."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import capi, indist, ood
from .run import DEFAULT_OUT, MODELS_DIR, MODEL_FILES, SPEED_BINS, log


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def train_speed_hist(root) -> np.ndarray:
    """Histogram of every agent-frame speed in the train split (all shards)."""
    from citra_data.loader import list_shards
    h = np.zeros(len(SPEED_BINS) - 1, dtype=np.int64)
    for p in list_shards("train", root):
        with np.load(p, allow_pickle=False) as z:
            h += np.histogram(z["track_speed"], SPEED_BINS)[0]
    return h


def speed_figure(out: Path, data_root):
    plt = _mpl()
    raw = {}
    for n in ["itra", "control_itra_last_timestep", "control_itra"]:
        p = out / "raw" / f"indist_{n}.json"
        if p.exists():
            raw[n] = json.loads(p.read_text())
    if not raw:
        log("speed figure: no in-distribution raw results")
        return
    train = train_speed_hist(data_root)
    centres = 0.5 * (SPEED_BINS[1:] + SPEED_BINS[:-1])
    dens = lambda h: np.asarray(h, dtype=np.float64) / max(1, np.sum(h)) / np.diff(SPEED_BINS)
    any_raw = next(iter(raw.values()))
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    axs[0].bar(centres, dens(train), width=0.5, color="0.6", label="train split, all agent-frames")
    axs[0].plot(centres, dens(any_raw["speed_hist_data_8s"]), "k-", lw=1.5, label="evaluated val egos (8 s)")
    axs[0].set_title("(a) Dataset")
    axs[1].plot(centres, dens(any_raw["speed_hist_data_8s"]), "k-", lw=1.5, label="data: val egos (8 s)")
    colours = {"itra": "tab:green", "control_itra_last_timestep": "tab:orange", "control_itra": "tab:blue"}
    for n, d in raw.items():
        axs[1].plot(centres, dens(d["speed_hist_rollout_8s"]), color=colours[n], lw=1.5,
                    label=f"{indist.MODEL_LABELS[n]} rollouts")
    axs[1].set_title("(b) Models (ego, unconditioned, 8 s, libcitra)")
    for a in axs:
        a.set_xlabel("speed (m/s)")
        a.set_xlim(0, 30)
        a.set_yscale("log")
        a.set_ylim(1e-3, 2)
        a.legend(fontsize=8)
    axs[0].set_ylabel("density (log scale)")
    fig.tight_layout()
    fig.savefig(out / "speed_distribution.png", dpi=110)
    plt.close(fig)
    stats = {"train_agent_frames": int(train.sum()), "bins": SPEED_BINS.tolist(), "train_hist": train.tolist()}
    for n, d in raw.items():
        h = np.asarray(d["speed_hist_rollout_8s"], dtype=np.float64)
        g = np.asarray(d["speed_hist_data_8s"], dtype=np.float64)
        stats[n] = {"rollout_mean": float((h * centres).sum() / h.sum()), "data_mean": float((g * centres).sum() / g.sum()),
                    "rollout_frac_below_0.5": float(h[0] / h.sum()), "data_frac_below_0.5": float(g[0] / g.sum()),
                    "total_variation_vs_data": float(0.5 * np.abs(h / h.sum() - g / g.sum()).sum())}
    (out / "speed_distribution.json").write_text(json.dumps(stats, indent=1) + "\n")
    log(f"wrote {out}/speed_distribution.png")


def _label(img: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw
    im = Image.fromarray(img[..., :3].copy())
    d = ImageDraw.Draw(im)
    d.rectangle([0, 0, 8 + 6 * len(text), 14], fill=(0, 0, 0))
    d.text((4, 2), text, fill=(255, 255, 255))
    return np.asarray(im)


def _gif(path: Path, panels: list[list[np.ndarray]], labels, step_every, duration_ms=120):
    from PIL import Image
    n = max(len(p) for p in panels)
    frames = []
    for i in range(n):
        row = []
        for p, lab in zip(panels, labels):
            f = p[min(i, len(p) - 1)]
            t = min(i, len(p) - 1) * step_every * 0.1
            ended = " (ended)" if i >= len(p) else ""
            row.append(_label(f, f"{lab} t={t:4.1f}s{ended}"))
        frames.append(Image.fromarray(np.concatenate(row, axis=1)).convert("P", palette=Image.ADAPTIVE, colors=64))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0, optimize=True)


def ood_gifs(out: Path, model_path: Path, maps_root: Path):
    lib = capi.Citra()
    model = lib.load_model(model_path)
    cases = ood.load_cases()
    every = 4
    view = {"meters_per_pixel": 0.35, "width": 240, "height": 240}
    # waypoint following: the roundabout case, no condition vs waypoints
    for case, name in [(3, "ood_waypoints_roundabout.gif"), (0, "ood_waypoints_three_way.gif")]:
        town = cases["locations"][case]
        net = maps_root / f"carla_{town}.net.xml"
        m = lib.load_map(net)
        init = ood.make_init(cases, case, 0, False, ood.LaneIndex(net))
        panels, labels = [], []
        for cond in ["-", "W"]:
            fr = []
            ep = ood.run_episode(model, m, init, 7, cond, frames=fr, frame_every=every, view=view)
            panels.append(fr)
            labels.append(f"{'waypoints' if cond == 'W' else 'no condition'}: {ep['waypoints_reached']} wp")
        _gif(out / name, panels, labels, every)
        log(f"wrote {out}/{name}")
    # target speeds on the Town01 case
    case = 4
    net = maps_root / f"carla_{cases['locations'][case]}.net.xml"
    m = lib.load_map(net)
    init = ood.make_init(cases, case, 0, False, ood.LaneIndex(net))
    panels, labels = [], []
    for kmh in [0, 35, 70]:
        fr = []
        ep = ood.run_episode(model, m, init, 7, "TS", kmh / 3.6, frames=fr, frame_every=every, view=view)
        panels.append(fr)
        labels.append(f"{kmh} km/h: vmax {ep['speeds'].max() * 3.6:.0f}")
    _gif(out / "ood_target_speeds.gif", panels, labels, every)
    log(f"wrote {out}/ood_target_speeds.gif")


def indist_samples_png(out: Path, model_path: Path, data_root, n_segments=4, samples=6, T=80, seed=0):
    """Top-down (library) of a few val segments with the 6 sampled W/TS
    rollouts (blue) and the recording (red); the waypoint is the red cross."""
    plt = _mpl()
    lib = capi.Citra()
    model = lib.load_model(model_path)
    refs = indist.select_segments(data_root, 200, seed=seed)
    segs, maps = indist.SegmentCache(data_root), indist.MapCache(lib, data_root)
    rng = np.random.default_rng(1)
    picks = []
    for i in rng.permutation(len(refs)):
        seg = segs.get(refs[i])
        if np.linalg.norm(seg.states[0, T - 1, :2] - seg.states[0, 0, :2]) > 25:     # moving egos only
            picks.append(refs[i])
        if len(picks) == n_segments:
            break
    fig, axs = plt.subplots(1, n_segments, figsize=(4 * n_segments, 4.2))
    mpp, W = 0.3, 400
    for ax, ref in zip(np.atleast_1d(axs), picks):
        seg = segs.get(ref)
        m = maps.get(seg.map_path)
        prep = indist.prepare(seg, m, T)
        trajs = [indist.rollout(model, m, prep, T, indist.sample_seed(ref, k), prep.gt[-1, :2], float(prep.gt[-1, 3]))[0]
                 for k in range(samples)]
        c = 0.5 * (prep.gt[0, :2] + prep.gt[-1, :2])
        sc = capi.Scene(None, m)
        sc.add_agent(prep.bodies[0], prep.gt[0], capi.MODE_HOST)
        for k in range(prep.host.shape[1]):
            sc.add_agent(prep.bodies[k + 1], prep.host[0, k], capi.MODE_HOST)
        sc.set_lights(prep.lights[0])
        img = sc.topdown(c, mpp, W, W)
        px = lambda xy: ((xy[..., 0] - c[0]) / mpp + W / 2, W / 2 - (xy[..., 1] - c[1]) / mpp)
        ax.imshow(img[..., :3])
        for tr in trajs:
            ax.plot(*px(tr[:, :2]), color="tab:blue", lw=1, alpha=0.8)
        ax.plot(*px(prep.gt[:, :2]), color="red", lw=1.5)
        ax.plot(*px(prep.gt[-1:, :2]), "x", color="red", ms=9, mew=2)
        ax.set_title(f"{seg.location}\n{Path(ref[0]).name}#{ref[1]}", fontsize=8)
        ax.set_axis_off()
    fig.suptitle("Control-ITRA, W/TS (last-timestep conditions), 8 s: 6 samples (blue) vs recording (red); start = frame 0 boxes",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "indist_samples.png", dpi=90)
    plt.close(fig)
    log(f"wrote {out}/indist_samples.png")


def make_all(out: Path = DEFAULT_OUT, override=None, data_root=None):
    from citra_data.loader import DEFAULT_ROOT
    data_root = Path(data_root or DEFAULT_ROOT)
    speed_figure(out, data_root)
    mp = Path(override) if override else MODELS_DIR / MODEL_FILES["control_itra"]
    if not mp.exists():
        log(f"{mp} missing: no rollout renders")
        return
    indist_samples_png(out, mp, data_root)
    ood_gifs(out, mp, data_root / "maps")
