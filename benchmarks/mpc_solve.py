"""Per-step MPC solve time: ours vs plain OSQP vs do-mpc on the same landing problem.

    .venv/bin/python benchmarks/mpc_solve.py [--steps 1200] [--json]

Same as ``mpc-landing bench mpc``; needs ``pip install -e '.[bench]'`` for OSQP and do-mpc
(each is reported missing otherwise).  Target (issue 3): median <= 0.1 ms, p99 <= 0.5 ms.
"""

import sys

from mpc_landing.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "mpc", *sys.argv[1:]]))
