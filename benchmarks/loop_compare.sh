#!/usr/bin/env bash
# bench loop of two source trees, alternated in one run (speeds compare as ratios on a shared
# machine):  benchmarks/loop_compare.sh OLD_TREE NEW_TREE [ROUNDS]
# e.g. git worktree add /tmp/base 1ec3dd5 && benchmarks/loop_compare.sh /tmp/base . 3
set -euo pipefail
py=${PYTHON:-.venv/bin/python}
py="$(cd "$(dirname "$py")" && pwd)/$(basename "$py")"
for i in $(seq "${3:-3}"); do
  for dir in "$1" "$2"; do
    dir=$(readlink -f "$dir")
    (cd "$dir" && "$py" -c "
import sys, json; sys.path.insert(0, '$dir')
import mpc_landing; assert mpc_landing.__file__.startswith('$dir'), mpc_landing.__file__
from mpc_landing.bench import loop_bench
r = loop_bench(60.0)
print('$dir', $i, json.dumps({k: {'x_realtime': round(v['realtime_factor'], 1),
                                  'x_realtime_best': round(v['realtime_factor_best'], 1),
                                  'us_per_step': round(v['us_per_step'], 1)} for k, v in r.items()}))
")
  done
done
