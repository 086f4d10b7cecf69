#!/usr/bin/env bash
# Prepares .gpu/ (git-ignored through .git/info/exclude) for a training turn
# on the device tool's GPU machine, which reaches nothing outside and takes
# at most 64 MiB of carried files: a stripped libcitra.so and a subset of
# the training shards (the full manifest.json, so the data hash in the run
# history stays the same; the phase records how many segments it had).
#
#   onnx/scripts/gpu_prepare.sh [SUBSET_MB]      # default 36
#   then, with the device tool:  run(command="bash onnx/scripts/gpu_train.sh 8", carry=[".gpu"], timeout_s=600)
#   and copy the returned files into the run's directory (see gpu_train.sh).
#
# The run is the recipe line's (onnx/runs/LINE names it; RUN=onnx/runs/NAME
# picks another), its data the line's (onnx/runs/LINE's second word, a data
# set under onnx/datasets/; CITRA_DATA=DIR picks another), and when the line
# reads "RUN DATA + SUPPLEMENT ..." a quarter of the budget goes to the
# supplement's shards (.gpu/supplement; gpu_train.sh passes it on).
#
# The subset rotates with the run's current step, so successive turns see
# different shards.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
budget_mb="${1:-36}"
read -r line_run line_data line_plus line_supplement _ < "$root/onnx/runs/LINE"
data="${CITRA_DATA:-$root/onnx/datasets/$line_data}"
supplement=""
if [ "${line_plus:-}" = "+" ]; then supplement="$root/onnx/datasets/$line_supplement"; fi
run="$root/${RUN:-onnx/runs/$line_run}"
echo "${RUN:-onnx/runs/$line_run}" > "$root/.gpu.run"
grep -qx '/.gpu/' "$root/.git/info/exclude" 2>/dev/null || echo '/.gpu/' >> "$root/.git/info/exclude"
rm -rf "$root/.gpu" && mkdir -p "$root/.gpu/data"
mv "$root/.gpu.run" "$root/.gpu/run"
cp "$root/target/release/libcitra.so" "$root/.gpu/libcitra.so"
strip --strip-debug "$root/.gpu/libcitra.so"
step=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['step'])" "$run/history.json" 2>/dev/null || echo 0)
subset() {  # subset SRC DST MB: manifest, maps, 4 val shards and train shards up to MB
  cp "$1/manifest.json" "$2/"
  cp -rL "$1/maps" "$2/maps"   # -L: a combined data set (combine_datasets.py) holds links
  python3 - "$1" "$2" "$3" "$step" <<'PY'
import os, random, shutil, sys
src, dst, budget, step = sys.argv[1], sys.argv[2], float(sys.argv[3]) * 2**20, int(sys.argv[4])
used = sum(os.path.getsize(os.path.join(dp, f)) for dp, _, fs in os.walk(dst) for f in fs)
val = sorted(os.path.join(dp, f) for dp, _, fs in os.walk(os.path.join(src, "val"), followlinks=True) for f in fs)[:4]
train = sorted(os.path.join(dp, f) for dp, _, fs in os.walk(os.path.join(src, "train"), followlinks=True) for f in fs)
random.Random(step).shuffle(train)
picked = 0
for f in val + train:
    size = os.path.getsize(f)
    if used + size > budget:
        continue
    out = os.path.join(dst, os.path.relpath(f, src))
    os.makedirs(os.path.dirname(out), exist_ok=True)
    shutil.copyfile(f, out)
    used += size
    picked += f in train
print(f"{dst}: {picked} of {len(train)} train shards, {used / 2**20:.1f} MiB in all")
PY
}
if [ -n "$supplement" ]; then
  mkdir -p "$root/.gpu/supplement"
  # its maps (a copy of the data's) come on top of its quarter
  maps_mb=$(du -sm "$supplement/maps" | cut -f1)
  subset "$supplement" "$root/.gpu/supplement" "$(python3 -c "print($budget_mb / 4 + $maps_mb)")"
  subset "$data" "$root/.gpu/data" "$(python3 -c "print($budget_mb * 3 / 4)")"
else
  subset "$data" "$root/.gpu/data" "$budget_mb"
fi
du -sh "$root/.gpu"
