"""Simulated seconds per wall second of the full landing loop, MPC and LQ (K3 = 1).

    .venv/bin/python benchmarks/loop.py [--seconds 60] [--json]

Same as ``mpc-landing bench loop``.  Targets (issue 6): >= 200x real time with the MPC,
>= 1000x with LQ.
"""

import sys

from mpc_landing.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "loop", *sys.argv[1:]]))
