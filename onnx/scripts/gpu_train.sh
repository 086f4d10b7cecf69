#!/usr/bin/env bash
# Runs ON the device tool's GPU machine (PyTorch preinstalled there, Python
# 3.12): resumes onnx/runs/control-itra/ckpt.pt (the committed checkpoint
# travels with the working tree), trains on CUDA for MINUTES minutes
# (rendering stays on the CPU, through the carried .gpu/libcitra.so) and
# writes the checkpoint, history and log to $OUT. Back here:
#   cp <files_at>/{ckpt.pt,history.json,train.log} onnx/runs/control-itra/  and commit.
# Prepare .gpu/ first with onnx/scripts/gpu_prepare.sh.
set -euo pipefail
minutes="${1:-8}"
cd "$(dirname "$0")/../.."
export CITRA_LIB="$PWD/.gpu/libcitra.so" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
python3 onnx/scripts/train.py --variant control-itra --device cuda --data .gpu/data \
  --minutes "$minutes" --threads 8 --no-export --eval-segments 0 2>&1 | tail -n 60
out="${OUT:-/tmp/gpu_out}"
mkdir -p "$out"
cp onnx/runs/control-itra/ckpt.pt onnx/runs/control-itra/history.json onnx/runs/control-itra/train.log "$out/"
ls -la "$out"
