#!/usr/bin/env python3
"""Export trained checkpoints to ONNX (the runtime's contract), check them
with Python onnxruntime against torch, time them, copy the proposed model to
onnx/models/default.onnx and draw the training curves.

    onnx/.venv-train/bin/python onnx/scripts/export.py --all --default --plots
    onnx/.venv-train/bin/python onnx/scripts/export.py --variant control-itra --checkpoint onnx/runs/control-itra/ckpt.pt --out /tmp/m.onnx

train.py already exports at the end of a run; this re-exports from a
checkpoint (e.g. after an interrupted run) and makes the default copy.
"""
import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx"))

from citra_train.train import VARIANTS  # noqa: E402


def export_variant(variant, ckpt, out=None, training_data=None, weights="model"):
    import torch
    from citra_train.data import dataset_version
    from citra_train.export import bench, check_export, export_onnx, make_spec
    from citra_train.model import Core, ModelConfig
    ck = torch.load(ckpt, weights_only=False, map_location="cpu")
    if ck.get("variant") not in (None, variant):
        raise SystemExit(f"{ckpt} holds variant {ck['variant']!r}, not {variant!r}")
    core = Core(ModelConfig.from_dict(ck["model_cfg"]))
    if weights == "ema" and "ema" not in ck:
        raise SystemExit(f"{ckpt} holds no weight average (train with --ema-decay)")
    core.load_state_dict(ck[weights])
    core.eval()
    out = Path(out) if out else ROOT / "onnx" / "models" / VARIANTS[variant][1]
    data = training_data or dataset_version((ck.get("args") or {}).get("data"))
    from citra_train.train import training_record
    training = training_record(ck["state"], ck.get("recipe", {}), ck.get("data_hash", "unknown")) if "recipe" in ck else None
    if training is not None:
        training["weights"] = weights if weights == "model" else f"ema (decay {ck['recipe'].get('ema_decay')}, since step {ck['state'].get('ema_since')})"
        if weights == "ema" and ck.get("averaged_from"):     # average_checkpoints.py: the mean of several runs' averages
            training["weights"] = f"mean of {len(ck['averaged_from'])} checkpoints' ema (decay {ck['recipe'].get('ema_decay')})"
            training["averaged_from"] = [{k: a[k] for k in ("checkpoint", "sha256_16", "step")} for a in ck["averaged_from"]]
    export_onnx(core, out, make_spec(core, variant, data, training=training))
    err = check_export(core, out)
    b = bench(out)
    size = out.stat().st_size
    if size > 10 * 1024 * 1024:
        raise SystemExit(f"{out} is {size / 1e6:.1f} MB, over the 10 MB limit")
    info = {"variant": variant, "onnx": str(out), "bytes": size, "max_abs_err_torch_vs_ort": err, "bench": b,
            "steps": ck["state"]["step"], "train_minutes": ck["state"]["elapsed"] / 60, "weights": weights}
    print(json.dumps(info))
    return info


def dataset_version_of(root):
    """The version string of the dataset at `root` (None: let the checkpoint say)."""
    if root is None:
        return None
    from citra_train.data import dataset_version
    return dataset_version(root)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", choices=list(VARIANTS))
    ap.add_argument("--all", action="store_true", help="every variant with a checkpoint in runs/<variant>/")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--weights", choices=["model", "ema"], default="model",
                    help="the optimiser's weights (default) or their moving average (runs trained with --ema-decay)")
    ap.add_argument("--runs", default=str(ROOT / "onnx" / "runs"))
    ap.add_argument("--data", default=None,
                    help="dataset root whose version the spec names (default: the one the checkpoint recorded, else onnx/datasets/v2)")
    ap.add_argument("--default", action="store_true", help="copy onnx/models/control_itra.onnx to onnx/models/default.onnx")
    ap.add_argument("--plots", action="store_true", help="training curves into onnx/training_plots/")
    args = ap.parse_args()
    todo = []
    if args.variant:
        todo.append((args.variant, args.checkpoint or Path(args.runs) / args.variant / "ckpt.pt"))
    if args.all:
        todo += [(v, Path(args.runs) / v / "ckpt.pt") for v in VARIANTS if (Path(args.runs) / v / "ckpt.pt").exists()]
    for v, ck in todo:
        export_variant(v, ck, args.out if args.variant else None, dataset_version_of(args.data), args.weights)
    if args.default:
        src = ROOT / "onnx/models/control_itra.onnx"
        if not src.exists():
            raise SystemExit(f"{src} does not exist: train or export control-itra first")
        shutil.copyfile(src, ROOT / "onnx/models/default.onnx")
        print(f"copied {src} -> onnx/models/default.onnx")
    if args.plots:
        from citra_train.plots import plot_all
        for p in plot_all(Path(args.runs), ROOT / "onnx/training_plots", list(VARIANTS)):
            print(f"wrote {p}")


if __name__ == "__main__":
    main()
