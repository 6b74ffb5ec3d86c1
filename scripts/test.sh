#!/usr/bin/env bash
# Bootstrap the venv, lint with ruff, then run the test suite.
# Usage: scripts/test.sh [PYTEST_ARGS...]   e.g. scripts/test.sh -k interfaces -x
#        scripts/test.sh -m "not slow"
# Exits non-zero on any lint error or test failure, and when pytest collects no tests.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

# ROS traffic stays on loopback; every test picks its own ROS_DOMAIN_ID (test/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

bash "$ROOT/scripts/bootstrap.sh"

# Lint and tests both run, so one report shows every problem; either failing fails the run.
echo "[test] ruff check ." >&2
lint=0
"$ROOT/.venv/bin/ruff" check . || lint=$?

echo "[test] pytest $*" >&2
tests=0
"$ROOT/.venv/bin/python" -m pytest "$@" || tests=$?
if [[ $tests -eq 5 ]]; then
  echo "[test] error: pytest collected no tests" >&2
fi

if [[ $lint -ne 0 ]]; then
  echo "[test] FAILED: ruff found problems (see above; many are fixable with .venv/bin/ruff check --fix)" >&2
  exit "$lint"
fi
exit "$tests"
