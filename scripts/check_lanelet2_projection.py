#!/usr/bin/env python3
"""Reference data for citra's UTM projector, made with the real lanelet2.

Run in the test venv (build/pyenv has lanelet2 from onnx/requirements-test.txt):
    build/pyenv/bin/python scripts/check_lanelet2_projection.py

(a) Writes tests/fixtures/projection/lanelet2_reference.json: a grid of our
    own lat/lon points over the area the CARLA maps cover (near 0, 0), plus a
    few farther ones, with lanelet2's x, y under UtmProjector(Origin(0, 0)).
    Checked by the Rust test map::lanelet2::tests::projection_matches_lanelet2.
(b) Writes the Town03 reference of the Rust test
    map::lanelet2::tests::town03_nodes_match_lanelet2 into
    build/lanelet2-reference (scripts/lanelet2_town03_reference.py, which
    `make test` runs itself).
"""
import json
import os
import sys
from pathlib import Path

import lanelet2
from lanelet2.core import GPSPoint
from lanelet2.io import Origin
from lanelet2.projection import UtmProjector

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REFERENCE = os.path.join(ROOT, "tests", "fixtures", "projection", "lanelet2_reference.json")


def reference_points():
    # 14 x 14 grid over +-0.0065 deg (about +-720 m, the CARLA towns' extent).
    n = 14
    pts = [(-0.0065 + 0.013 * i / (n - 1), -0.0065 + 0.013 * j / (n - 1)) for i in range(n) for j in range(n)]
    # A few farther points: kilometres away, across the equator, in zone 30 (west of 0).
    pts += [(0.05, 0.05), (-0.05, -0.05), (0.5, -0.5), (-1.0, 2.0), (1.0, -0.9)]
    return pts


def write_reference():
    proj = UtmProjector(Origin(0.0, 0.0))
    rows = []
    for lat, lon in reference_points():
        p = proj.forward(GPSPoint(lat, lon, 0.0))
        rows.append({"lat": lat, "lon": lon, "x": p.x, "y": p.y})
    doc = {
        "generator": "scripts/check_lanelet2_projection.py with lanelet2 1.2.3",
        "projector": "UtmProjector(Origin(0, 0)), useOffset=true",
        "points": rows,
    }
    with open(REFERENCE, "w") as f:
        # One point a line: small and diff-friendly.
        head = json.dumps({k: v for k, v in doc.items() if k != "points"})[:-1]
        f.write(head + ', "points": [\n')
        f.write(",\n".join(json.dumps(r) for r in rows))
        f.write("\n]}\n")
    print(f"wrote {len(rows)} points to {REFERENCE}")


def write_town03_nodes():
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from lanelet2_town03_reference import write_town03_nodes as write

    out = Path(ROOT) / "build" / "lanelet2-reference"
    out.mkdir(parents=True, exist_ok=True)
    write(out)


if __name__ == "__main__":
    write_reference()
    write_town03_nodes()
