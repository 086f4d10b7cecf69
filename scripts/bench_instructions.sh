#!/usr/bin/env bash
# Instruction counts (callgrind, exact and independent of machine load) per
# birdview, per model call and per agent-step. Each figure is the difference
# of two runs with different repetition counts, so loading, warm-up and
# process start cancel (NOTES.md section 7). Needs valgrind.
#
#   scripts/bench_instructions.sh [MAP] [AGENTS]
#     MAP: a .net.xml / .osm / .json (default: the bench's generated grid;
#          make bench-instructions uses onnx/datasets/v2/maps/carla_Town03.net.xml when present)
#     AGENTS: default 100
#   MODEL=FILE.onnx to bench another model (default: the embedded one).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
map="${1:-}"
agents="${2:-100}"
bin="$(ls -t "$root"/target/release/deps/instructions-* 2>/dev/null | grep -v '\.d$' | head -1)"
[ -x "$bin" ] || { echo "build it first: cargo build --release --bench instructions" >&2; exit 1; }
# the binary runs outside cargo, which would set ORT_DYLIB_PATH (.cargo/config.toml)
export CITRA_ONNXRUNTIME="${CITRA_ONNXRUNTIME:-$root/third_party/onnxruntime/libonnxruntime.so}"
extra=()
[ -n "$map" ] && extra+=(--map "$map")
[ -n "${MODEL:-}" ] && extra+=(--model "$MODEL")
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
count() { # what reps -> total instructions of the run
  valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.out" "$bin" --what "$1" --agents "$agents" --reps "$2" "${extra[@]}" >"$tmp/stdout" 2>"$tmp/log" \
    || { cat "$tmp/log" >&2; exit 1; }
  local n
  n=$(awk '/^summary:/ {print $2}' "$tmp/cg.out")
  [ -n "$n" ] && grep -q "^$1: " "$tmp/stdout" || { cat "$tmp/log" >&2; echo "bench run '$1 x $2' failed" >&2; exit 1; }
  echo "$n"
}
per() { # what reps_lo reps_hi units_per_rep -> instructions per unit
  local lo hi
  lo=$(count "$1" "$2"); hi=$(count "$1" "$3")
  python3 -c "print(round(($hi - $lo) / (($3 - $2) * $4)))"
}
view=$(per render 1 3 "$agents")
call=$(per model 1 3 1)
step=$(per step 1 3 "$agents")
python3 - "$agents" "$view" "$call" "$step" "${map:-generated grid}" <<'PY'
import sys
n, view, call, step, m = int(sys.argv[1]), *map(int, sys.argv[2:5]), sys.argv[5]
model_agent = call / n
print(f"instructions (callgrind), {n} agents, map {m}")
print(f"| per birdview | per model call (batch {n}) | model per agent | per agent-step | non-model share of a step |")
print("|---:|---:|---:|---:|---:|")
print(f"| {view:,} | {call:,} | {model_agent:,.0f} | {step:,} | {max(0.0, 1 - model_agent / step):.0%} |")
PY
