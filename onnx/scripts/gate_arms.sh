#!/usr/bin/env bash
# Gate the arms of an A/B at one checkpoint, one gate at a time (a gate takes both cores).
#
#   onnx/scripts/gate_arms.sh STEP OUT_DIR RUN [RUN ...]
#
# For each run (a folder under onnx/runs): take its snapshot at STEP when it has one
# (trained with --snapshot-every: the run may go on training), else wait until its
# training has stopped (it was started with --pause-at STEP) and check that the
# checkpoint is at STEP; export the weight average (EMA) to /tmp/RUN_STEP.onnx and
# write the gate report to OUT_DIR/RUN_STEP.
# Progress goes to /work/logs/gate_arms.done, a line per finished arm.
set -euo pipefail
step=$1; out=$2; shift 2
cd "$(dirname "$0")/../.."
log=/work/logs/gate_arms.done
mkdir -p /work/logs
for run in "$@"; do
  ck="onnx/runs/$run/snapshots/step_$step.pt"   # a run trained with --snapshot-every: no need to stop it
  if [ ! -f "$ck" ]; then
    ck="onnx/runs/$run/ckpt.pt"
    while pgrep -f "train.py.*--run-dir onnx/runs/$run( |$)" >/dev/null; do sleep 30; done
    at=$(python3 -c "import json; print(json.load(open('onnx/runs/$run/history.json'))['step'])")
    if [ "$at" -lt "$step" ]; then echo "$run: checkpoint at $at, not $step" | tee -a "$log"; exit 1; fi
  fi
  onnx/.venv-train/bin/python onnx/scripts/export.py --variant control-itra \
    --checkpoint "$ck" --out "/tmp/${run}_$step.onnx" \
    --data onnx/datasets/v1-8s --weights ema
  build/pyenv/bin/python onnx/scripts/evaluate.py gate --model "/tmp/${run}_$step.onnx" \
    --out "$out/${run}_$step" --parts indist,towns,tde,sumo --jobs 2 --data onnx/datasets/v1-8s \
    || [ -s "$out/${run}_$step/gate.json" ]   # the gate exits 1 when a gate fails: expected
  echo "$run $step $(date -u +%H:%M)" >> "$log"
done
