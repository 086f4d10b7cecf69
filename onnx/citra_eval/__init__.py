"""Evaluation of the exported models through libcitra (the paper's Tables 1-5); see onnx/EVAL.md."""

import sys
from pathlib import Path

# The pipeline binds libcitra through the checkout's own package (python/citra,
# which finds the checkout's target/release/libcitra.so), installed or not:
# the training venv does not install it.
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2] / "python")
if _PACKAGE_ROOT not in sys.path:
    sys.path.insert(0, _PACKAGE_ROOT)
