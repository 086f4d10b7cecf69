"""Shared fixtures of the package tests, and the skip rule of `make test`.

Under `make test` (CITRA_TESTS_REQUIRE_ALL=1) a test that cannot run FAILS
instead of being skipped, as in onnx/tests: the test environment has the
library, a C compiler, ONNX Runtime and network access for the fresh-venv
install, so a skip there means something is missing.
"""
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# The checkout's package, whether or not it is installed in this environment.
sys.path.insert(0, str(REPO / "python"))

import citra  # noqa: E402

REQUIRE_ALL = os.environ.get("CITRA_TESTS_REQUIRE_ALL") == "1"
MAPS = REPO / "tests" / "fixtures" / "maps"
BAD_MODELS = REPO / "tests" / "fixtures" / "models"
FIXTURE_MODEL = REPO / "onnx" / "models" / "fixture.onnx"
HEADER = REPO / "include" / "citra.h"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if REQUIRE_ALL and rep.skipped and not hasattr(rep, "wasxfail"):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped under CITRA_TESTS_REQUIRE_ALL=1 (make test needs every test to run): {reason}"


@pytest.fixture(scope="session")
def lib_available():
    if citra.find_library() is None:
        pytest.skip("libcitra.so is not built (make lib) and CITRA_LIB is not set")


@pytest.fixture(scope="session")
def junction(lib_available) -> citra.Map:
    """tests/fixtures/maps/tiny.net.xml: a four-way SUMO junction at (60, 60)
    with a traffic-light program; lanes 3.2 m wide."""
    return citra.Map.load(MAPS / "tiny.net.xml")


@pytest.fixture(scope="session")
def fixture_model(lib_available) -> citra.Model:
    """The hand-made controller with the real contract (keeps 8 m/s or the
    target speed, steers towards the waypoint)."""
    return citra.Model.load(FIXTURE_MODEL)
