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

from mpc_landing.model import AR_DRONE
from mpc_landing.trials.simulated import run_landing
import paired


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
    return paired.outcome(run_landing(sc, "mpc", seed,
                                      model=dataclasses.replace(AR_DRONE, altitude_std=std)))


def main(argv: list[str]) -> int:
    return paired.main(argv, "altitude_ab", __doc__, _fly, variants, "0.01,0",
                       "altitude_std values (m)", lambda v: f"altitude_std {v:g} m")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
