"""The lander's height filter side by side on the same seeds: the vehicle model's
``altitude_std`` (m; 0: the navdata altitude read as it is, onboard/height.py), the MPC, camera
model.

    .venv/bin/python benchmarks/altitude_ab.py [SCENARIO] [SEEDS] [WORKERS] [--first-seed N]
        [--variants 0.01,0]

The rows and the paired comparison are ``paired.py``'s.  The twenty-fourth session's filter
against the raw altitude: ``altitude_ab.py s1_wind 2000 2 --first-seed 1000``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.model import AR_DRONE
from mpc_landing.trials.simulated import run_landing
from paired import fly_side_by_side


def variants(text: str) -> list[float]:
    """``--variants``: comma-separated altitude_std values (m), each a valid model's."""
    out = []
    for item in text.split(","):
        try:
            out.append(dataclasses.replace(AR_DRONE, altitude_std=float(item)).altitude_std)
        except ValueError as exc:
            why = str(exc) if "altitude_std" in str(exc) else "expected a number (m)"
            raise argparse.ArgumentTypeError(f"{item!r}: {why}") from None
    return out


def _fly(job):
    sc, std, seed = job
    r = run_landing(sc, "mpc", seed, model=dataclasses.replace(AR_DRONE, altitude_std=std))
    return r.success, r.touchdown_error_m if r.success else np.nan


def main(argv: list[str]) -> int:
    ap = Parser(prog="altitude_ab", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=1000)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    ap.add_argument("--variants", type=variants, default=variants("0.01,0"),
                    help="comma-separated altitude_std values (m); the first is the reference")
    a = ap.parse_args(argv)
    fly_side_by_side(_fly, a.scenario, range(a.first_seed, a.first_seed + a.seeds), a.workers,
                     a.variants, lambda v: f"altitude_std {v:g} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
