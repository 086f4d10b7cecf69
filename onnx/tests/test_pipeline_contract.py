"""The pipeline binds libcitra once (the `citra` package, python/citra) and
takes the runtime's numbers from it; the data's own conventions agree."""
import re
import sys
from pathlib import Path

ONNX = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ONNX))

import citra_eval.capi as capi  # noqa: E402
import citra_train.render as render  # noqa: E402
from citra_data import conventions  # noqa: E402

import citra  # noqa: E402  (on the path through citra_train / citra_eval)


def test_one_binding():
    assert capi.CitraError is render.CitraError is citra.CitraError
    assert capi.Map is render.Map is citra.Map
    sources = [p for p in ONNX.rglob("*.py") if not {"runs", "datasets"} & set(p.relative_to(ONNX).parts)
               and not any(part.startswith(".venv") for part in p.parts)]
    assert len(sources) > 30
    with_ctypes = [str(p.relative_to(ONNX)) for p in sources
                   if re.search(r"^\s*(import ctypes|from ctypes)", p.read_text(), re.M)]
    assert with_ctypes == [], "bind libcitra through the citra package (python/citra), not ctypes"


def test_the_datas_conventions_are_the_runtimes():
    c = citra.contract()
    assert conventions.DT == c["dt"]                  # the data's frame period is the runtime's step
    assert (conventions.LIGHT_OFF, conventions.LIGHT_RED, conventions.LIGHT_YELLOW, conventions.LIGHT_GREEN) == \
        tuple(citra.LightState)
    assert max(abs(conventions.PARK_X), abs(conventions.PARK_Y)) < c["max_coordinate"]

