#!/usr/bin/env bash
# Instruction counts (callgrind, exact and independent of machine load) per
# birdview, per model call and per agent-step. Only the bench's measured_*
# functions are counted (--toggle-collect: loading and warm-up stay out;
# ONNX Runtime's warm-up varies by millions of instructions from run to
# run), and each figure is the difference of two runs with different
# repetition counts, so what the first repetition does once (a tile drawn,
# a buffer grown) cancels too (NOTES.md section 7). Needs valgrind.
#
#   scripts/bench_instructions.sh [MAP] [AGENTS]
#     MAP: a .net.xml / .osm / .json (default: the bench's generated grid;
#          make bench-instructions uses onnx/datasets/v2/maps/carla_Town03.net.xml when present)
#     AGENTS: default 100
#   MODEL=FILE.onnx to bench another model (default: the embedded one).
#   PARTS="render step" to count only some parts (default: render model step);
#     PARTS=pyort adds Python onnxruntime's batch-1 call of the same model
#     (benches/support/ort_python_calls.py; PYTHON=... with onnxruntime,
#     default build/pyenv/bin/python): compare it with PARTS=model at AGENTS=1.
#   WARMUP=N warm-up steps before counting (default 3; fewer for big scenes).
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
extra+=(--warmup "${WARMUP:-3}")
parts="${PARTS:-render model step}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
count() { # what reps -> "total model": instructions of the run, and those inside Model::run
  valgrind --tool=callgrind --toggle-collect="*measured_*" --callgrind-out-file="$tmp/cg.out" "$bin" --what "$1" --agents "$agents" --reps "$2" "${extra[@]}" >"$tmp/stdout" 2>"$tmp/log" \
    || { cat "$tmp/log" >&2; exit 1; }
  local n m
  n=$(awk '/^summary:/ {print $2}' "$tmp/cg.out")
  [ -n "$n" ] && grep -q "^$1: " "$tmp/stdout" || { cat "$tmp/log" >&2; echo "bench run '$1 x $2' failed" >&2; exit 1; }
  m=$(callgrind_annotate --inclusive=yes --auto=no --threshold=100 "$tmp/cg.out" 2>/dev/null \
      | awk '/citra::model::Model::run( |$)/ && !/closure/ {gsub(",", "", $1); if ($1 + 0 > m) m = $1 + 0} END {printf "%.0f\n", m}')
  echo "$n ${m:-0}"
}
per() { # what reps_lo reps_hi units_per_rep -> "all non_model": instructions per unit
  local lo hi
  lo=$(count "$1" "$2"); hi=$(count "$1" "$3")
  python3 -c "
lo, hi = [int(v) for v in '$lo'.split()], [int(v) for v in '$hi'.split()]
u = ($3 - $2) * $4
print(round((hi[0] - lo[0]) / u), round(((hi[0] - hi[1]) - (lo[0] - lo[1])) / u))"
}
pyort() { # Python onnxruntime: instructions per batch-1 call (whole process, two call counts differenced)
  local py="${PYTHON:-$root/build/pyenv/bin/python}" model="${MODEL:-$root/onnx/models/default.onnx}" a b
  for n in 50 150; do
    valgrind --tool=callgrind --callgrind-out-file="$tmp/py$n.out" "$py" "$root/benches/support/ort_python_calls.py" "$model" "$n" >"$tmp/py.stdout" 2>"$tmp/py.log" \
      || { cat "$tmp/py.log" >&2; exit 1; }
  done
  a=$(awk '/^summary:/ {print $2}' "$tmp/py50.out"); b=$(awk '/^summary:/ {print $2}' "$tmp/py150.out")
  python3 -c "print(f'Python onnxruntime, batch 1: {($b - $a) / 100:,.0f} instructions per call (model $model)')"
}
case " $parts " in *" pyort "*) pyort;; esac
view=0; call=0; step=0; step_rest=0
case " $parts " in *" render "*) read -r view _ < <(per render 1 3 "$agents");; esac
case " $parts " in *" model "*) read -r call _ < <(per model 1 3 1);; esac
case " $parts " in *" step "*) read -r step step_rest < <(per step 1 3 "$agents");; esac
python3 - "$agents" "$view" "$call" "$step" "$step_rest" "${map:-generated grid}" <<'PY'
import sys
n, view, call, step, rest, m = int(sys.argv[1]), *map(int, sys.argv[2:6]), sys.argv[6]
print(f"instructions (callgrind), {n} agents, map {m}")
print(f"| per birdview | per model call (batch {n}) | model per agent | per agent-step | non-model per agent-step | non-model share of a step |")
print("|---:|---:|---:|---:|---:|---:|")
f = lambda v: f"{v:,.0f}" if v else "-"
share = f"{rest / step:.0%}" if step else "-"
print(f"| {f(view)} | {f(call)} | {f(call / n)} | {f(step)} | {f(rest)} | {share} |")
PY
