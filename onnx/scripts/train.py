#!/usr/bin/env python3
"""Train ITRA / Control-ITRA on onnx/datasets/v2 and export the ONNX model.

    onnx/.venv-train/bin/python onnx/scripts/train.py --quick                  # ~1 min smoke run
    onnx/.venv-train/bin/python onnx/scripts/train.py --variant control-itra --minutes 55
    onnx/.venv-train/bin/python onnx/scripts/train.py --variant itra --minutes 27 --resume

Logs, checkpoints (every few minutes) and summaries go to runs/<variant>/;
the model to onnx/models/<variant>.onnx (see onnx/MODEL_CARD.md).
Needs target/release/libcitra.so (`make lib`; CITRA_LIB overrides the path).
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_train.train import main  # noqa: E402

if __name__ == "__main__":
    main()
