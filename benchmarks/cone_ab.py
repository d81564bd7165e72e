"""FINAL's descent cone side by side on the same seeds: its radius at the pad and its floor
(``SequencerSettings.final_cone_radius`` / ``final_cone_floor``), the MPC, camera model.

    .venv/bin/python benchmarks/cone_ab.py [SCENARIO] [SEEDS] [WORKERS] [--first-seed N]
        [--variants 0:0.05,0.03:0.05]

Each variant is RADIUS:FLOOR (m); the rows and the paired comparison are ``paired.py``'s.
The twenty-second session's radius 0 against the 0.03 before:
``cone_ab.py s1_wind 2000 2 --first-seed 1000 --variants 0:0.05,0.03:0.05``.
"""

from __future__ import annotations

import argparse
import sys

from mpc_landing.onboard.states import SequencerSettings
from mpc_landing.trials.simulated import run_landing
import paired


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
    return paired.outcome(run_landing(sc, "mpc", seed, sequencer=SequencerSettings(
        final_cone_radius=radius, final_cone_floor=floor)))


def main(argv: list[str]) -> int:
    return paired.main(argv, "cone_ab", __doc__, _fly, variants, "0:0.05,0.03:0.05",
                       "RADIUS:FLOOR pairs (m)", lambda v: f"radius {v[0]:g} m, floor {v[1]:g} m")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
