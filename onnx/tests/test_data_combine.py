"""onnx/scripts/combine_datasets.py: a training root from two builds, by links.
The quick build (make build/dataset-quick/manifest.json, or CITRA_DATA) is the base;
the added build is one of its training locations copied under another name."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "onnx"))
sys.path.insert(0, str(ROOT / "onnx" / "scripts"))

from citra_data.loader import DEFAULT_ROOT, list_shards, manifest_content_hash  # noqa: E402
from combine_datasets import combine  # noqa: E402


def _added_build(base: Path, tmp: Path, name: str) -> Path:
    """A build holding one location: the base's first training location, renamed."""
    mb = json.loads((base / "manifest.json").read_text())
    src = sorted(p.name for p in (base / "train").iterdir())[0]
    add = tmp / "added"
    (add / "train").mkdir(parents=True)
    (add / "maps").mkdir()
    shutil.copytree(base / "train" / src, add / "train" / name)
    shutil.copy(base / mb["locations"][src]["map"], add / "maps" / f"{name}.net.xml")
    loc = dict(mb["locations"][src], map=f"maps/{name}.net.xml")
    (add / "manifest.json").write_text(json.dumps({
        "dataset": "citra-sim-test", "plans": mb["plans"], "locations": {name: loc},
        "segments": {"train": {name: mb["segments"]["train"][src]}},
        "runs": [dict(r, location=name) for r in mb["runs"] if r["location"] == src and r["split"] == "train"]}))
    return add


def test_combined_root_holds_both_training_sets_and_the_base_validation(tmp_path):
    base = Path(DEFAULT_ROOT)
    if not (base / "manifest.json").exists():
        pytest.fail(f"{base}/manifest.json missing: build the quick dataset (CITRA_DATA=build/dataset-quick)")
    add = _added_build(base, tmp_path, "copy_location")
    out = tmp_path / "combined"
    m = combine(base, add, out)
    mb = json.loads((base / "manifest.json").read_text())
    assert m["dataset"] == f"{mb['dataset']}+added"
    assert set(m["locations"]) == set(mb["locations"]) | {"copy_location"}
    assert m["totals"]["train"] == mb["totals"]["train"] + m["segments"]["train"]["copy_location"]
    assert m["combined"]["base"]["hash"] == manifest_content_hash(base)
    assert m["combined"]["added"]["hash"] == manifest_content_hash(add)
    # every training shard of both, the validation split the base's own
    assert len(list_shards("train", out)) == len(list_shards("train", base)) + len(list_shards("train", add))
    assert [p.name for p in list_shards("val", out)] == [p.name for p in list_shards("val", base)]
    assert (out / "maps" / "copy_location.net.xml").resolve() == (add / "maps" / "copy_location.net.xml").resolve()
    assert manifest_content_hash(out) not in (manifest_content_hash(base), manifest_content_hash(add))


def test_more_runs_of_a_location_join_it_and_a_shard_in_both_is_refused(tmp_path):
    base = Path(DEFAULT_ROOT)
    if not (base / "manifest.json").exists():
        pytest.fail(f"{base}/manifest.json missing: build the quick dataset (CITRA_DATA=build/dataset-quick)")
    name = sorted(p.name for p in (base / "train").iterdir())[0]
    add = _added_build(base, tmp_path, name)           # the same location, the same shard names
    r = subprocess.run([sys.executable, str(ROOT / "onnx/scripts/combine_datasets.py"), str(base), str(add),
                        "--out", str(tmp_path / "combined")], capture_output=True, text=True)
    assert r.returncode != 0 and "in both builds" in r.stderr
    assert not (tmp_path / "combined").exists()
    # renamed as later runs (what make_dataset.py --more-runs writes): they join the location
    for f in sorted((add / "train" / name).iterdir()):
        f.rename(f.with_name("run9" + f.name[-5:]))
    m = combine(base, add, tmp_path / "combined")
    mb = json.loads((base / "manifest.json").read_text())
    assert m["segments"]["train"][name] == 2 * mb["segments"]["train"][name]
    assert set(m["locations"]) == set(mb["locations"])
    n_base = len(list((base / "train" / name).iterdir()))
    assert len(list((tmp_path / "combined" / "train" / name).iterdir())) == 2 * n_base
