"""Detector speed (ms per frame) at 320x240 and 640x360: ``mpc-landing bench vision``."""

import sys

from mpc_landing.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "vision", *sys.argv[1:]]))
