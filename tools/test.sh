#!/usr/bin/env bash
# Set up (idempotent) and run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# two workers (pytest-xdist), each test module on one of them with its module's fixtures:
# on 2 cores the suite takes about 0.6 x its time in one process
exec .venv/bin/python -m pytest -q -n 2 --dist loadfile tests "$@"
