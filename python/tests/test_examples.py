"""The examples run and write the pictures they promise."""
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

EXAMPLES = REPO / "python" / "examples"


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("script, size, words", [
    ("scene_png.py", (600, 600), "agent 3:"),
    ("plot_rollout.py", (1200, 550), "parked (host)"),
])
def test_example_writes_its_picture(tmp_path, lib_available, script, size, words):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out.png"
    r = subprocess.run([sys.executable, str(EXAMPLES / script), str(out)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env={"PYTHONPATH": str(REPO / "python"), "PATH": "/usr/bin:/bin", "MPLCONFIGDIR": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    assert words in r.stdout and f"wrote {out}" in r.stdout and png_size(out) == size


def test_the_ppo_example_trains_and_evaluates_a_few_hundred_steps(tmp_path, lib_available):
    """python/examples/train_ppo.py end to end at a toy size (256 training
    steps, one validation episode per driver): the policy is saved, the table
    has PPO's and Control-ITRA's rows. Not a training run."""
    pytest.importorskip("stable_baselines3")
    import json
    import os
    import citra.torchdrive as tdv
    from conftest import FIXTURE_MODEL
    out = tmp_path / "ppo"
    r = subprocess.run([sys.executable, str(EXAMPLES / "train_ppo.py"), "--out", str(out), "--max-timesteps", "256",
                        "--envs", "2", "--n-steps", "64", "--n-epochs", "1", "--eval-episodes", "1", "--eval-cases", "4",
                        "--model", str(FIXTURE_MODEL)], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, PYTHONPATH=str(REPO / "python"), CITRA_CACHE=str(tdv.cache_dir())))
    assert r.returncode == 0, r.stderr
    train = json.loads((out / "train.json").read_text())
    assert train["timesteps"] >= 256 and train["cpu_s"] > 0 and (out / "ppo_waypoint_suite.zip").exists()
    rows = json.loads((out / "eval.json").read_text())
    assert [x["driver"] for x in rows] == ["ppo", "control-itra"] and all(x["episodes"] == 1 for x in rows)
    assert all(0 <= x["collision"] + x["offroad"] + x["red_light"] <= 1 and 1 <= x["length"] <= 200 for x in rows)
    assert "| ppo |" in (out / "eval.md").read_text()


def test_the_traffic_comparison_runs(lib_available):
    """python/examples/compare_traffic.py at a toy size: one episode, 30
    steps, both kinds of traffic, one table row each."""
    import os
    import citra.torchdrive as tdv
    r = subprocess.run([sys.executable, str(EXAMPLES / "compare_traffic.py"), "--episodes", "1", "--steps", "30",
                        "--split", "validation"], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=str(REPO / "python"), CITRA_CACHE=str(tdv.cache_dir())))
    assert r.returncode == 0, r.stderr
    rows = [line for line in r.stdout.splitlines() if line.startswith("| model |") or line.startswith("| rules |")]
    assert len(rows) == 2 and all(int(line.split("|")[2]) > 10 for line in rows), r.stdout
