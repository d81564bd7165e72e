"""FINAL's descent cone side by side on the same seeds: its radius at the pad and its floor
(``SequencerSettings.final_cone_radius`` / ``final_cone_floor``), the MPC, camera model.

    .venv/bin/python benchmarks/cone_ab.py [SCENARIO] [SEEDS] [WORKERS] [--first-seed N]
        [--variants 0:0.05,0.03:0.05]

Each variant is RADIUS:FLOOR (m); the rows and the paired comparison are ``paired.py``'s.  The twenty-second session's radius 0 against the 0.03 before:
``cone_ab.py s1_wind 2000 2 --first-seed 1000 --variants 0:0.05,0.03:0.05``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.onboard.states import SequencerSettings
from mpc_landing.trials.simulated import run_landing
from paired import fly_side_by_side


def variants(text: str) -> list[tuple[float, float]]:
    """``--variants``: comma-separated RADIUS:FLOOR pairs, each a valid sequencer setting."""
    out = []
    for item in text.split(","):
        try:
            radius, floor = (float(v) for v in item.split(":"))
            SequencerSettings(final_cone_radius=radius, final_cone_floor=floor)
        except ValueError as exc:
            why = str(exc) if ":" in item else "expected RADIUS:FLOOR"
            raise argparse.ArgumentTypeError(f"{item!r}: {why}") from None
        out.append((radius, floor))
    return out


def _fly(job):
    sc, (radius, floor), seed = job
    r = run_landing(sc, "mpc", seed, sequencer=SequencerSettings(final_cone_radius=radius,
                                                                  final_cone_floor=floor))
    return r.success, r.touchdown_error_m if r.success else np.nan


def main(argv: list[str]) -> int:
    ap = Parser(prog="cone_ab", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=1000)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    ap.add_argument("--variants", type=variants, default=variants("0:0.05,0.03:0.05"),
                    help="comma-separated RADIUS:FLOOR pairs (m); the first is the reference")
    a = ap.parse_args(argv)
    fly_side_by_side(_fly, a.scenario, range(a.first_seed, a.first_seed + a.seeds), a.workers,
                     a.variants, lambda v: f"radius {v[0]:g} m, floor {v[1]:g} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
