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
