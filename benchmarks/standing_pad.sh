#!/usr/bin/env bash
# Every registered controller on the standing pad, calm air and the 0.05 m/s^2 turbulence of
# experiments/static.toml: success over SEEDS seeds (default 50) with its Wilson 95 % interval.
#   benchmarks/standing_pad.sh [SEEDS]
set -euo pipefail
bin=${MPC_LANDING:-.venv/bin/mpc-landing}
for c in $("${PYTHON:-.venv/bin/python}" -c "from mpc_landing.control.registry import CONTROLLERS; print(*CONTROLLERS)"); do
  for s in static_calm static; do
    "$bin" land --controller "$c" --scenario "$s" --seeds "${1:-50}"
  done
done
