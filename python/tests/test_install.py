"""`pip install ./python[onnxruntime]` in a fresh virtual environment: the
wheel bundles libcitra.so, ONNX Runtime comes from the onnxruntime wheel,
and a scene steps from outside the checkout. Needs PyPI (or pip's cache)."""
import subprocess
import sys
import textwrap

from conftest import REPO

import citra


def test_pip_install_in_a_fresh_venv(tmp_path, lib_available):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    install = subprocess.run([str(py), "-m", "pip", "install", "-q", f"{REPO / 'python'}[onnxruntime]"],
                             capture_output=True, text=True, timeout=600)
    assert install.returncode == 0, install.stdout + install.stderr
    code = textwrap.dedent(f"""
        import citra
        site = {str(venv)!r}
        assert str(citra.library_path()).startswith(site), citra.library_path()
        with citra.Scene(citra.Map.load({str(REPO / 'tests/fixtures/maps/tiny.net.xml')!r}), citra.Model.default()) as sc:
            a = sc.add_agent((20.0, 58.4, 0.0, 5.0))
            sc.step()
            assert sc.agent(a).state.x > 20.0
        assert str(citra.runtime_path()).startswith(site + "/lib"), citra.runtime_path()
        print(citra.version(), citra.contract()["dt"])
    """)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}       # no CITRA_LIB, no checkout on the path
    r = subprocess.run([str(py), "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [citra.version(), str(citra.contract()["dt"])]
