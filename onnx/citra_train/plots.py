"""Training curves from runs/<variant>/ckpt.pt (or history.json) into onnx/training_plots/."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

KEYS = [("loss", "loss (-ELBO bound, free bits)"), ("nll_pos", "NLL position"), ("nll_heading", "NLL heading"),
        ("nll_speed", "NLL speed"), ("kl", "KL per step (nats)"), ("ade_post", "ADE under q (m)")]


def load_history(run_dir: Path):
    h = run_dir / "history.json"
    if h.exists():
        d = json.loads(h.read_text())
        return d["history"], d["val"]
    ck = run_dir / "ckpt.pt"
    if ck.exists():
        import torch
        st = torch.load(ck, weights_only=False, map_location="cpu")["state"]
        return st["history"], st["val"]
    return None, None


def smooth(y, k=10):
    y = np.asarray(y, dtype=float)
    if len(y) < k:
        return y
    c = np.convolve(y, np.ones(k) / k, mode="valid")
    return np.r_[np.full(k - 1, np.nan), c]


def plot_all(runs_root: Path, out_dir: Path, variants):
    out_dir.mkdir(parents=True, exist_ok=True)
    data = {}
    for v in variants:
        hist, val = load_history(runs_root / v)
        if hist:
            data[v] = (hist, val)
    if not data:
        return []
    written = []
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for ax, (k, title) in zip(axes.flat, KEYS):
        for v, (hist, _) in data.items():
            x = np.array([r["elapsed"] for r in hist]) / 60
            y = np.array([r[k] for r in hist])
            ax.plot(x, y, alpha=0.25)
            ax.plot(x, smooth(y), label=v, color=ax.lines[-1].get_color())
        ax.set_title(title)
        ax.set_xlabel("training minutes")
        if k in ("loss", "nll_pos", "nll_heading", "nll_speed"):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes.flat[0].legend()
    fig.suptitle("Training (batch means; thin: per log line, thick: moving average of 10)")
    fig.tight_layout()
    p = out_dir / "training_curves.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for v, (_, val) in data.items():
        x = np.array([r["elapsed"] for r in val]) / 60
        axes[0].plot(x, [r["elbo"] for r in val], "o-", label=v)
        axes[1].plot(x, [r["prior_ade"] for r in val], "o-", label=v)
        axes[2].plot(x, [r["prior_fde"] for r in val], "o-", label=v)
    for ax, t in zip(axes, ["val -ELBO per step (fixed 48 val segments, 4 s)", "val closed-loop ADE, prior, no conditions (m)",
                            "val closed-loop FDE at 4 s, prior, no conditions (m)"]):
        ax.set_title(t, fontsize=10)
        ax.set_xlabel("training minutes")
        ax.grid(alpha=0.3)
    axes[0].set_yscale("log")
    axes[0].legend()
    fig.tight_layout()
    p = out_dir / "validation_curves.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    return written
