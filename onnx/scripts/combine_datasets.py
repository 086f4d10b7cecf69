#!/usr/bin/env python3
"""One training root from two builds: the base build as it is, plus the
training locations of another (its train split only), by symbolic links.

    python onnx/scripts/combine_datasets.py onnx/datasets/v1-8s onnx/datasets/carla-8s --out onnx/datasets/v1-8s-carla

The validation and held-out splits stay the base's, so the gate's
in-distribution part (the base's validation split) is unchanged. The
manifest is the base's with the added locations, their segment counts and
both builds' content hashes under "combined"; training records its hash.
A location in both builds is an error (which one would train?).
"""
import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from citra_data.loader import manifest_content_hash  # noqa: E402


def combine(base: Path, added: Path, out: Path) -> dict:
    base, added, out = base.resolve(), added.resolve(), out.resolve()
    mb = json.loads((base / "manifest.json").read_text())
    ma = json.loads((added / "manifest.json").read_text())
    new_locs = sorted(p.name for p in (added / "train").iterdir() if p.is_dir())
    clash = [n for n in new_locs if (base / "train" / n).exists() or n in mb["locations"]]
    if clash:
        raise SystemExit(f"locations in both builds: {', '.join(clash)}")
    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"{out} exists and is not empty")
    (out / "maps").mkdir(parents=True, exist_ok=True)
    (out / "train").mkdir()
    for split in ("val", "ood"):
        if (base / split).exists():
            (out / split).symlink_to(base / split)
    for f in sorted((base / "maps").iterdir()):
        (out / "maps" / f.name).symlink_to(f)
    for loc in sorted(p.name for p in (base / "train").iterdir() if p.is_dir()):
        (out / "train" / loc).symlink_to(base / "train" / loc)
    for loc in new_locs:
        (out / "train" / loc).symlink_to(added / "train" / loc)
        m = ma["locations"][loc].get("map")
        if m:
            (out / m).symlink_to(added / m)
    m = dict(mb)
    m["dataset"] = f"{mb['dataset']}+{added.name}"
    m["locations"] = {**mb["locations"], **{n: ma["locations"][n] for n in new_locs}}
    seg = {k: dict(v) for k, v in mb["segments"].items()}
    seg.setdefault("train", {}).update({n: ma["segments"]["train"][n] for n in new_locs})
    m["segments"] = seg
    m["totals"] = {k: sum(v.values()) for k, v in seg.items()}
    m["runs"] = mb["runs"] + [r for r in ma["runs"] if r["split"] == "train" and r["location"] in new_locs]
    m["combined"] = {"base": {"name": base.name, "dataset": mb["dataset"], "hash": manifest_content_hash(base)},
                     "added": {"name": added.name, "dataset": ma["dataset"], "hash": manifest_content_hash(added),
                               "plans": ma["plans"], "locations": new_locs, "splits": ["train"]}}
    (out / "manifest.json").write_text(json.dumps(m, indent=1, sort_keys=True))
    return m


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", type=Path)
    ap.add_argument("added", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    m = combine(a.base, a.added, a.out)
    print(f"{a.out}: {m['dataset']}, {m['totals']} segments, content hash {manifest_content_hash(a.out)}")


if __name__ == "__main__":
    main()
