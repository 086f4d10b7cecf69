#!/usr/bin/env python3
"""Average the weight averages (EMA) of several checkpoints into one (a "model soup").

    onnx/.venv-train/bin/python onnx/scripts/average_checkpoints.py --out /tmp/soup.pt CKPT [CKPT ...]

Neighbouring checkpoints of one line differ on the gate by as much as an A/B
moves (the model card, eighteenth stretch); their mean is a candidate that
this noise hurts less. The checkpoints must share the model configuration
(the same birdview planes), as the branches of one line do. The output is the
first checkpoint with its "ema" replaced by the uniform mean of every
checkpoint's "ema" and "averaged_from" listing the inputs; export it with
`export.py --weights ema`. It is a candidate to gate, not a checkpoint to
resume (its optimiser state is the first input's).
"""
from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import torch


def sha16(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def average(paths: list[Path]) -> dict:
    cks = [torch.load(p, weights_only=False, map_location="cpu") for p in paths]
    for p, ck in zip(paths, cks):
        if ck.get("ema") is None:
            raise SystemExit(f"{p} holds no weight average (trained without --ema-decay)")
        if ck["model_cfg"] != cks[0]["model_cfg"]:
            raise SystemExit(f"{p}: model configuration differs from {paths[0]}'s: "
                             f"{ck['model_cfg']} vs {cks[0]['model_cfg']}")
    out = dict(cks[0])
    out["ema"] = {k: (sum(ck["ema"][k] for ck in cks) / len(cks)) if v.dtype.is_floating_point else v
                  for k, v in cks[0]["ema"].items()}
    out["averaged_from"] = [{"checkpoint": str(p), "sha256_16": sha16(p), "step": ck["state"]["step"],
                             "recipe": ck["recipe"]} for p, ck in zip(paths, cks)]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    if len(a.checkpoints) < 2:
        ap.error("average needs two or more checkpoints")
    torch.save(average(a.checkpoints), a.out)
    print(f"wrote {a.out}: the mean of {len(a.checkpoints)} weight averages")


if __name__ == "__main__":
    main()
