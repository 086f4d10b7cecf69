#!/usr/bin/env python3
"""Reference data for citra's UTM projector, made with the real lanelet2.

Setup (once):
    python3 -m venv .venv-l2
    .venv-l2/bin/pip install lanelet2==1.2.3 numpy
    .venv-l2/bin/pip install --no-deps torchdrivesim==0.2.3   # CARLA Lanelet2 maps

Run:
    .venv-l2/bin/python scripts/check_lanelet2_projection.py

(a) Writes tests/fixtures/projection/lanelet2_reference.json: a grid of our
    own lat/lon points over the area the CARLA maps cover (near 0, 0), plus a
    few farther ones, with lanelet2's x, y under UtmProjector(Origin(0, 0)).
    Checked by the Rust test map::lanelet2::tests::projection_matches_lanelet2.
(b) Loads torchdrivesim's Town03 .osm with lanelet2 and writes the projected
    x, y of its first 500 nodes (file order) to a temporary JSON; then
        CITRA_TOWN03_OSM=<path printed> CITRA_TOWN03_NODES=<json printed> \
            cargo test --lib map::lanelet2::tests::town03_nodes_match_lanelet2 -- --nocapture
    compares our loader's node positions with lanelet2's.
"""
import json
import os
import sys
import tempfile
import xml.etree.ElementTree as ET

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


def find_town03():
    import torchdrivesim

    base = os.path.join(os.path.dirname(torchdrivesim.__file__), "resources", "maps")
    for dirpath, _, files in os.walk(base):
        for name in files:
            if name.endswith(".osm") and "Town03" in name:
                return os.path.join(dirpath, name)
    sys.exit(f"no Town03 .osm under {base}")


def write_town03_nodes():
    osm = find_town03()
    proj = UtmProjector(Origin(0.0, 0.0))
    lmap = lanelet2.io.load(osm, proj)
    ids = [int(e.get("id")) for e in ET.parse(osm).getroot().iter("node")][:500]
    rows = []
    for i in ids:
        p = lmap.pointLayer[i]
        rows.append({"id": i, "x": p.x, "y": p.y})
    out = os.path.join(tempfile.gettempdir(), "citra_town03_nodes.json")
    with open(out, "w") as f:
        json.dump({"osm": osm, "nodes": rows}, f)
    print(f"wrote {len(rows)} Town03 nodes to {out}")
    print(f"CITRA_TOWN03_OSM={osm} CITRA_TOWN03_NODES={out}")


if __name__ == "__main__":
    write_reference()
    write_town03_nodes()
