"""Evaluation of the exported models through libcitra (the paper's Tables 1-5); see onnx/EVAL.md."""
