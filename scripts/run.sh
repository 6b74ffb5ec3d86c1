#!/usr/bin/env bash
# Bootstrap the venv, then run the default embedded session: objectworld simulator, expert
# and inverted demonstrators, learner and recorder over DDS on loopback.
# Usage: scripts/run.sh [lirl session ARGS...]   (see: scripts/run.sh --help)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain of its own unless the caller chose one (viewers must use the same ROS_DOMAIN_ID).
if [[ -z "${ROS_DOMAIN_ID:-}" ]]; then
  export ROS_DOMAIN_ID=$(( 1 + $$ % 101 ))
fi
echo "[run] ROS_DOMAIN_ID=$ROS_DOMAIN_ID, discovery on localhost" >&2

bash "$ROOT/scripts/bootstrap.sh"
exec "$ROOT/.venv/bin/lirl" session "$@"
