"""Pad filter speed (us per predict and update): ``mpc-landing bench estimator``."""

import sys

from mpc_landing.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "estimator", *sys.argv[1:]]))
