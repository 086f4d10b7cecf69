"""Under `make test` (CITRA_TESTS_REQUIRE_ALL=1) a test that cannot run
FAILS instead of being skipped: CI installs torch, SUMO and ONNX Runtime and
generates the quick dataset, so a skip there means something is missing.
Without the variable (a developer's partial set-up) skips stay skips.

Dataset-dependent tests read the dataset at $CITRA_DATA (default
onnx/datasets/v2); `make test` points it at the quick dataset it generates.
"""
import os

import pytest

REQUIRE_ALL = os.environ.get("CITRA_TESTS_REQUIRE_ALL") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if REQUIRE_ALL and rep.skipped and not hasattr(rep, "wasxfail"):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped under CITRA_TESTS_REQUIRE_ALL=1 (make test needs every test to run): {reason}"
