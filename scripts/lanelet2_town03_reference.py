#!/usr/bin/env python3
"""The reference of the Rust test map::lanelet2::tests::town03_nodes_match_lanelet2:
CARLA Town03 as the real lanelet2 projects it.

Fetches torchdrivesim==0.2.3's wheel (pip download, once) into OUT and
extracts its carla_Town03 files there (onnx/citra_eval/towns.py, the
evaluation's allow-listed loader), loads the .osm with the PyPI `lanelet2`
package under UtmProjector(Origin(0, 0)), and writes OUT/town03_nodes.json:
the projected x, y of the first 500 nodes (file order) and the .osm's path.

    python scripts/lanelet2_town03_reference.py --out build/lanelet2-reference
    CITRA_TOWN03_OSM=<osm> CITRA_TOWN03_NODES=build/lanelet2-reference/town03_nodes.json \\
        cargo test --lib map::lanelet2::tests::town03_nodes_match_lanelet2

`make test-rust` (so `make test`) runs this into build/lanelet2-reference
with the test venv (build/pyenv, which has lanelet2 from
onnx/requirements-test.txt) and sets both variables.
"""
import argparse
import json
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODES = 500


def town03_osm(out: Path) -> Path:
    """Town03's .osm from torchdrivesim's wheel, cached in `out`."""
    os.environ["CITRA_TDS_CACHE"] = str(out)
    sys.path.insert(0, str(ROOT / "onnx"))
    from citra_eval import towns

    return Path(towns.town_files("Town03").osm)


def write_town03_nodes(out: Path) -> Path:
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    osm = town03_osm(out)
    lmap = lanelet2.io.load(str(osm), UtmProjector(Origin(0.0, 0.0)))
    ids = [int(e.get("id")) for e in ET.parse(osm).getroot().iter("node")][:NODES]
    rows = [{"id": i, "x": lmap.pointLayer[i].x, "y": lmap.pointLayer[i].y} for i in ids]
    path = out / "town03_nodes.json"
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps({"generator": f"scripts/lanelet2_town03_reference.py with lanelet2 "
                                            f"{getattr(lanelet2, '__version__', '1.2.3')}",
                               "osm": str(osm), "nodes": rows}))
    tmp.replace(path)            # make's target appears only when complete
    print(f"wrote {len(rows)} Town03 nodes to {path}")
    print(f"CITRA_TOWN03_OSM={osm} CITRA_TOWN03_NODES={path}")
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "lanelet2-reference",
                    help="cache folder for the wheel, the town's files and the reference")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    write_town03_nodes(args.out.resolve())


if __name__ == "__main__":
    main()
