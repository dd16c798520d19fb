#!/usr/bin/env bash
# Build tdem/_cholmod.so, tdem.solver's thin C shim over the system libcholmod (needs gcc and
# libsuitesparse-dev); rebuilt only when its source is newer. Called by tools/setup.sh.
# -ffp-contract=off: no multiply-add is fused, so the one pass's SIMD row loops give bitwise
# the scalar loop's factor (add -DTDEM_NO_SIMD for the scalar loop alone).
set -euo pipefail
cd "$(dirname "$0")/.."
so=tdem/_cholmod.so
if [ ! -f "$so" ] || [ tdem/_cholmod.c -nt "$so" ]; then
  gcc -O3 -ffp-contract=off -fPIC -shared -Wall -pthread -I/usr/include/suitesparse -o "$so.tmp" tdem/_cholmod.c -lcholmod
  mv "$so.tmp" "$so"
fi
