#!/usr/bin/env bash
# Runs ON the device tool's GPU machine (PyTorch preinstalled there, Python
# 3.12): resumes the ckpt.pt of the run gpu_prepare.sh chose (.gpu/run: the
# recipe line's, onnx/runs/LINE; the committed checkpoint travels with the
# working tree), trains on CUDA for MINUTES minutes (rendering stays on the
# CPU, through the carried .gpu/libcitra.so) and writes the checkpoint,
# history and log to $OUT. Back here:
#   cp <files_at>/{ckpt.pt,history.json,train.log} "$(cat .gpu/run)"/  and commit.
# Prepare .gpu/ first with onnx/scripts/gpu_prepare.sh.
set -euo pipefail
minutes="${1:-8}"
cd "$(dirname "$0")/../.."
export CITRA_LIB="$PWD/.gpu/libcitra.so" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
run="$(cat .gpu/run)"
supplement=()
if [ -d .gpu/supplement ]; then supplement=(--supplement .gpu/supplement); fi
python3 onnx/scripts/train.py --variant control-itra --run-dir "$run" --device cuda --data .gpu/data "${supplement[@]}" \
  --minutes "$minutes" --threads 8 --no-export --eval-segments 0 2>&1 | tail -n 60
out="${OUT:-/tmp/gpu_out}"
mkdir -p "$out"
cp "$run/ckpt.pt" "$run/history.json" "$run/train.log" "$out/"
ls -la "$out"
