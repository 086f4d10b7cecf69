"""Where libcitra.so and ONNX Runtime come from. Each case runs in a fresh
interpreter: a process loads each library once."""
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import REPO

import citra
from citra import CitraError, Status

PACKAGE = REPO / "python" / "citra"


def run_python(code: str, env_changes: dict, cwd: Path, pythonpath: list[Path] = ()) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("CITRA_LIB", "CITRA_ONNXRUNTIME", "ORT_DYLIB_PATH", "LD_LIBRARY_PATH", "PYTHONPATH")}
    env.update(env_changes)
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in pythonpath)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def bundled_copy(tmp_path, lib_available) -> Path:
    """This package copied elsewhere with libcitra.so inside it (as
    `pip install ./python` lays it out) and no ONNX Runtime beside it."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "citra", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    shutil.copy2(citra.library_path(), site / "citra" / "libcitra.so")
    return site


def test_citra_lib_comes_first_and_must_exist(tmp_path, monkeypatch, lib_available):
    monkeypatch.setenv("CITRA_LIB", str(tmp_path / "elsewhere.so"))
    assert citra.find_library() == tmp_path / "elsewhere.so"
    r = run_python("import citra; citra.version()", {"CITRA_LIB": str(tmp_path / "elsewhere.so")}, tmp_path,
                   [REPO / "python"])
    assert r.returncode != 0 and "elsewhere.so not found" in r.stderr and "CITRA_LIB" in r.stderr


def test_a_source_checkout_finds_its_own_build(monkeypatch, lib_available):
    monkeypatch.delenv("CITRA_LIB", raising=False)
    assert not (PACKAGE / "libcitra.so").exists()      # editable and source use bundle nothing
    assert citra.find_library() == REPO / "target" / "release" / "libcitra.so"


def test_a_bundled_copy_is_found_and_onnx_runtime_comes_from_the_wheel(bundled_copy, tmp_path):
    wheel = citra._library.onnxruntime_wheel_library()
    if wheel is None:
        pytest.skip("the onnxruntime wheel is not installed")
    r = run_python("""
        import citra
        print(citra.library_path())
        assert citra.runtime_path() is None           # not loaded before a model needs it
        model = citra.Model.default()
        print(citra.runtime_path())
        print(model.variant)
    """, {}, tmp_path, [bundled_copy])
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(bundled_copy / "citra" / "libcitra.so"), str(wheel), "control-itra"]


def test_without_any_onnx_runtime_loading_a_model_says_what_to_install(bundled_copy, tmp_path):
    # an `onnxruntime` package without its library shadows the installed wheel
    (tmp_path / "shadow" / "onnxruntime").mkdir(parents=True)
    (tmp_path / "shadow" / "onnxruntime" / "__init__.py").write_text("")
    r = run_python("""
        import citra
        try:
            citra.Model.default()
        except citra.CitraError as e:
            print(e.status.name, "|", e.message)
    """, {}, tmp_path, [bundled_copy, tmp_path / "shadow"])
    assert r.returncode == 0, r.stderr
    status, message = r.stdout.split(" | ")
    assert status == "RUNTIME" and "pip install onnxruntime" in message and "CITRA_ONNXRUNTIME" in message


def test_onnx_runtime_loads_once_per_process(fixture_model):
    loaded = citra.runtime_path()
    assert loaded is not None and loaded.exists()
    assert citra.init_runtime() == loaded                      # again: a no-op
    other = citra._library.onnxruntime_wheel_library()
    if other is None or other.resolve() == loaded.resolve():
        pytest.skip("needs a second ONNX Runtime file (the onnxruntime wheel's)")
    with pytest.raises(CitraError) as e:
        citra.init_runtime(other)
    assert e.value.status == Status.RUNTIME and "only once" in e.value.message


def test_a_library_of_another_api_version_is_refused(tmp_path, lib_available):
    r = run_python("""
        import citra, citra._cdefs
        citra._cdefs.HEADER_VERSION = (9, 9, 0)
        try:
            citra.version()
        except citra.CitraError as e:
            print(e.message)
    """, {}, tmp_path, [REPO / "python"])
    assert r.returncode == 0, r.stderr
    assert "this package binds the 9.9.0 header" in r.stdout
