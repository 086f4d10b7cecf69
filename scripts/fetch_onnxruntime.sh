#!/usr/bin/env bash
# Fetches the ONNX Runtime C library from the PyPI `onnxruntime` wheel into
# third_party/onnxruntime/ (git-ignored). The library is loaded at run time
# (ort's load-dynamic), so nothing links against it at build time.
set -euo pipefail
ORT_VERSION="${ORT_VERSION:-1.32.0}"
root="$(cd "$(dirname "$0")/.." && pwd)"
dest="$root/third_party/onnxruntime"
if [ -f "$dest/libonnxruntime.so" ] && [ "$(cat "$dest/VERSION" 2>/dev/null)" = "$ORT_VERSION" ]; then
  exit 0
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download -q --no-deps --only-binary=:all: \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --python-version 3.11 "onnxruntime==$ORT_VERSION" -d "$tmp"
wheel="$(ls "$tmp"/onnxruntime-*.whl)"
mkdir -p "$dest"
python3 - "$wheel" "$dest" "$ORT_VERSION" <<'PY'
import sys, zipfile, os
wheel, dest, ver = sys.argv[1:]
with zipfile.ZipFile(wheel) as z:
    name = next(n for n in z.namelist() if n.startswith("onnxruntime/capi/libonnxruntime.so."))
    data = z.read(name)
target = os.path.join(dest, os.path.basename(name))
with open(target, "wb") as f:
    f.write(data)
for link in ("libonnxruntime.so.1", "libonnxruntime.so"):
    p = os.path.join(dest, link)
    if os.path.lexists(p):
        os.remove(p)
    os.symlink(os.path.basename(name), p)
with open(os.path.join(dest, "VERSION"), "w") as f:
    f.write(ver)
print("onnxruntime", ver, "->", target)
PY
