#!/usr/bin/env python3
"""Per-gate difference of two gate reports in standard errors.

    python3 onnx/scripts/gate_z.py A/gate.json B/gate.json

For each gate both reports hold: A's and B's value, z = (B - A) / sqrt(se_A^2 + se_B^2)
signed so that z > 0 means B is better (lower for a "<=" gate, higher for ">="), and a
last line counting B better / worse / equal. This is how the model card's A/B tables
are read: a difference under ~1 SE is noise at the gate's sizes.
Standard library only, so it runs from any venv.
"""
import json
import math
import sys


def gate_rows(path):
    with open(path) as f:
        return {g["id"]: g for g in json.load(f)["gates"]}


def signed_z(a, b):
    se = math.hypot(a.get("se") or 0.0, b.get("se") or 0.0)
    diff = b["value"] - a["value"]
    if a["op"] == "<=":
        diff = -diff
    if se == 0.0:
        return 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
    return diff / se


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    a_rows, b_rows = gate_rows(argv[1]), gate_rows(argv[2])
    better = worse = equal = 0
    for gid, a in a_rows.items():
        b = b_rows.get(gid)
        if b is None:
            continue
        if a.get("label") != b.get("label"):   # the gate's definition changed between the reports
            print(f"{gid:40s} not compared: measured by different definitions")
            continue
        z = signed_z(a, b)
        if b["value"] == a["value"]:
            equal += 1
        elif z > 0:
            better += 1
        else:
            worse += 1
        print(f"{gid:40s} {a['value']:9.3f} -> {b['value']:9.3f}  z {z:+6.1f}")
    print(f"B better on {better}, worse on {worse}, equal on {equal}")


if __name__ == "__main__":
    main(sys.argv)
