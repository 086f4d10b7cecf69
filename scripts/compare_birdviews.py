#!/usr/bin/env python3
"""Compares two birdview dumps (benches/instructions.rs --what dump): the
largest difference per channel and how many values differ.

    scripts/compare_birdviews.py A.f32 B.f32 [--tolerance 1e-6]

Exits 1 when any value differs by more than the tolerance."""
import argparse
import sys

import numpy as np

CHANNELS = ["drivable_area", "lane_boundaries", "other_agents", "agent_fronts", "ego",
            "waypoint", "light_red", "light_yellow", "light_green"]

ap = argparse.ArgumentParser()
ap.add_argument("a")
ap.add_argument("b")
ap.add_argument("--tolerance", type=float, default=1e-6)
ap.add_argument("--side", type=int, default=64)
args = ap.parse_args()
a = np.fromfile(args.a, dtype="<f4")
b = np.fromfile(args.b, dtype="<f4")
if a.shape != b.shape:
    sys.exit(f"sizes differ: {a.size} vs {b.size} floats")
n = a.size // (len(CHANNELS) * args.side * args.side)
a = a.reshape(n, len(CHANNELS), -1)
b = b.reshape(n, len(CHANNELS), -1)
d = np.abs(a.astype(np.float64) - b)
print(f"{n} birdviews; identical: {bool((d == 0).all())}")
for k, name in enumerate(CHANNELS):
    dk = d[:, k]
    print(f"  {name:16s} max |diff| {dk.max():.3g}  values differing {int((dk > 0).sum())} of {dk.size}"
          f"  (> tolerance: {int((dk > args.tolerance).sum())})  sum a {a[:, k].sum():.1f} b {b[:, k].sum():.1f}")
sys.exit(1 if (d > args.tolerance).any() else 0)
