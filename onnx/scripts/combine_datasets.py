#!/usr/bin/env python3
"""One training root from two builds: the base build as it is, plus the
training split of another, by symbolic links.

    python onnx/scripts/combine_datasets.py onnx/datasets/v1-8s onnx/datasets/carla-8s --out onnx/datasets/v1-8s-carla
    python onnx/scripts/combine_datasets.py onnx/datasets/v1-8s onnx/datasets/more-v1 --out onnx/datasets/v1-8s-x3

The added build brings new locations (CARLA towns) or more runs of the
base's own locations (`make_dataset.py --more-runs`, the same maps, run
numbers after the base's). The validation and held-out splits stay the
base's, so the gate's in-distribution part (the base's validation split) is
unchanged. The manifest is the base's with the added locations, runs and
segment counts, and both builds' content hashes under "combined"; training
records its hash. A shard or a map that both builds hold under one name
but with other content is an error (which one would train?).
"""
import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from citra_data.loader import manifest_content_hash  # noqa: E402


def _link(src: Path, dst: Path):
    """dst -> src; an existing dst must be the same file (a shared map)."""
    if dst.exists() or dst.is_symlink():
        if dst.resolve().read_bytes() != src.read_bytes():
            raise SystemExit(f"{dst.name}: in both builds with other content")
        return
    dst.symlink_to(src)


def combine(base: Path, added: Path, out: Path) -> dict:
    base, added, out = base.resolve(), added.resolve(), out.resolve()
    mb = json.loads((base / "manifest.json").read_text())
    ma = json.loads((added / "manifest.json").read_text())
    new_locs = sorted(p.name for p in (added / "train").iterdir() if p.is_dir())
    for loc in new_locs:
        if loc not in ma["locations"]:
            raise SystemExit(f"{added}: train/{loc} is not in its manifest")
        clash = [f.name for f in (added / "train" / loc).iterdir() if (base / "train" / loc / f.name).exists()]
        if clash:
            raise SystemExit(f"train/{loc}/{clash[0]} in both builds")
    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"{out} exists and is not empty")
    (out / "maps").mkdir(parents=True, exist_ok=True)
    (out / "train").mkdir()
    for split in ("val", "ood"):
        if (base / split).exists():
            (out / split).symlink_to(base / split)
    for build in (base, added):
        for f in sorted((build / "maps").iterdir()):
            _link(f, out / "maps" / f.name)
        for d in sorted(p for p in (build / "train").iterdir() if p.is_dir()):
            (out / "train" / d.name).mkdir(exist_ok=True)
            for f in sorted(d.iterdir()):
                (out / "train" / d.name / f.name).symlink_to(f)
    m = dict(mb)
    m["dataset"] = f"{mb['dataset']}+{added.name}"
    m["locations"] = {**{n: ma["locations"][n] for n in new_locs}, **mb["locations"]}
    seg = {k: dict(v) for k, v in mb["segments"].items()}
    train = seg.setdefault("train", {})
    for n in new_locs:
        train[n] = train.get(n, 0) + ma["segments"]["train"][n]
    m["segments"] = seg
    m["totals"] = {k: sum(v.values()) for k, v in seg.items()}
    m["runs"] = mb["runs"] + [r for r in ma["runs"] if r["split"] == "train"]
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
