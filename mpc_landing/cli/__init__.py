"""Command line: argument parsing only; every command calls library functions.

Errors a user can cause end in one line on stderr naming the problem and exit code 2.
"""

from __future__ import annotations

import argparse
import sys

from . import bench, drone, heliport, land, study, thesis, vision
from .common import DefaultsFormatter, Parser, UsageError


DESCRIPTION = """\
Land a small quadcopter (AR.Drone class, or a PX4 / ArduPilot vehicle over MAVLink) on a
heliport carried by a ground robot: the thesis's identified plant and controllers, an MPC with
tilt constraints, the pad filter and camera, the heliport's firmware on a simulated ATmega8,
seeded studies with a comparison report, and live or rehearsed trials."""

EPILOG = """\
start here:
  mpc-landing land --scenario moving --plot landing.png   one simulated landing
  mpc-landing land --scenario s1_wind --seeds 100         success and error statistics
  mpc-landing study run experiments/studies/thesis_controllers.toml
  mpc-landing study report experiments/studies/thesis_controllers.sqlite --out out/study
  mpc-landing reproduce --out report                      the thesis's tables and figures
`mpc-landing COMMAND --help` gives each command's options and defaults."""


class Raw(argparse.RawDescriptionHelpFormatter, DefaultsFormatter):
    """The top level's description and examples as written."""


def build_parser():
    from .. import __version__

    p = Parser(prog="mpc-landing", description=DESCRIPTION, epilog=EPILOG,
               formatter_class=Raw)
    p.add_argument("--version", action="version", version=f"mpc-landing {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in (thesis, bench, vision, heliport, land, study, drone):
        module.add_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed one line of usage error
        return 2 if exc.code else 0
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"mpc-landing: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # (commands that keep partial results catch it themselves)
        what = " ".join(filter(None, (args.command, getattr(args, "what", None))))
        print(f"mpc-landing: stopped by Ctrl-C; {what} abandoned (nothing it had not written "
              f"is kept)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
