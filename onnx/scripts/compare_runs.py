#!/usr/bin/env python3
"""The validation curves of training runs side by side, at the steps they share.

    python3 onnx/scripts/compare_runs.py onnx/runs/line2-scratch onnx/runs/line2-cruise35
    python3 onnx/scripts/compare_runs.py RUN_A RUN_B --metric prior_offroad --metric elbo

Reads each run's history.json (train.py validates every 500 steps on the
same 48 validation segments) and prints one row per step every run has
reached: a quick read of an A/B's arms between gates, without stopping them.
The 48 segments make these figures noisy (an off-road share moves in steps
of 1/48); the gate (onnx/scripts/gate_arms.sh) is what decides.
"""
import argparse
import json
from pathlib import Path

METRICS = ("elbo", "nll_pos", "nll_speed", "prior_ade", "prior_offroad", "prior_collision")


def curves(run: Path) -> dict:
    hist = json.loads((run / "history.json").read_text())
    return {v["step"]: v for v in hist.get("val", [])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="run folders (onnx/runs/NAME)")
    ap.add_argument("--metric", action="append", choices=METRICS, help=f"columns (default: all of {', '.join(METRICS)})")
    a = ap.parse_args(argv)
    metrics = a.metric or list(METRICS)
    per_run = [curves(r) for r in a.runs]
    steps = sorted(set.intersection(*(set(c) for c in per_run)))
    names = [r.name for r in a.runs]
    print("| step | " + " | ".join(f"{m} {n}" for m in metrics for n in names) + " |")
    print("|---:|" + "---:|" * (len(metrics) * len(names)))
    for s in steps:
        cells = [f"{per_run[k][s][m]:.3f}" for m in metrics for k in range(len(names))]
        print(f"| {s} | " + " | ".join(cells) + " |")
    if not steps:
        print("(no validation step in common)")


if __name__ == "__main__":
    main()
