"""Command line: argument parsing only; every command calls library functions.

Errors a user can cause end in one line on stderr naming the problem and exit code 2.
"""

from __future__ import annotations

import sys

from . import bench, drone, heliport, land, study, thesis, vision
from .common import UsageError, Parser


def build_parser():
    from .. import __version__

    p = Parser(prog="mpc-landing", description=__doc__.splitlines()[0])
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


if __name__ == "__main__":
    sys.exit(main())
