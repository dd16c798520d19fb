#!/usr/bin/env bash
# Set up tdem on a fresh Debian 12 machine (idempotent): Debian's SuiteSparse and OpenBLAS,
# chromium (the browser the report tests open pages in), the CHOLMOD shim tdem/_cholmod.so
# (gcc), then a virtual environment .venv with the pinned Python packages and tdem installed
# editable.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
for pkg in gcc libsuitesparse-dev libopenblas0-pthread chromium; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

# tdem.solver's thin binding to the system libcholmod (rebuilt when its source is newer).
bash tools/build_shim.sh

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  if ! "$PY" -m venv .venv 2>/dev/null; then   # Debian's own python3 needs python3-venv
    rm -rf .venv
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
    "$PY" -m venv .venv
  fi
fi
stamp=.venv/.tdem-installed
if [ ! -f "$stamp" ] || [ requirements.txt -nt "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  # scikit-sparse builds from source against the numpy and Cython pinned here.
  .venv/bin/python -m pip install -q $(grep -E '^(numpy|scipy|cython|setuptools|wheel)==' requirements.txt)
  .venv/bin/python -m pip install -q --no-build-isolation -r requirements.txt
  .venv/bin/python -m pip install -q --no-build-isolation --no-deps -e .
  touch "$stamp"
fi
