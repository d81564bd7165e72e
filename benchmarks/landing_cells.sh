#!/usr/bin/env bash
# The issue-12 cells: S0 (calm), S1 (wind), S2 (curves) and S1 with the tilt limit at 20 deg
# (SCENARIOS to choose) x the MPC and the classical baselines (CONTROLLERS), SEEDS seeds each
# (default 1000) on WORKERS processes (default 2), camera model.  Prints per
# cell: success with its Wilson 95 % interval, touchdown error median / p95 / worst, yaw p95,
# time to land, failures counted by reason (one JSON line per cell with --json as $3).
#   benchmarks/landing_cells.sh [SEEDS] [WORKERS] [--json]
set -euo pipefail
bin=${MPC_LANDING:-.venv/bin/mpc-landing}
for s in ${SCENARIOS:-s0_calm s1_wind s2_curves s1_wind_tilt20}; do
  for c in ${CONTROLLERS:-mpc lqr-k3}; do
    "$bin" land --scenario "$s" --controller "$c" --seeds "${1:-1000}" --workers "${2:-2}" ${3:-}
  done
done
