"""mpc_landing: landing an AR.Drone-class quadcopter on a cooperative heliport.

Starts from M. Blaha, *Mobile heliport for the AR.Drone quadcopter*, CTU Prague 2012.
"""

from importlib.metadata import PackageNotFoundError as _NotFound, version as _version
from pathlib import Path as _Path

try:  # (pyproject.toml's, as installed: one copy of the number)
    __version__ = _version("mpc_landing")
except _NotFound:  # run from a source tree that was never installed
    __version__ = "0+unknown"

DATA = _Path(__file__).resolve().parent / "data"  # package data (data/README.md: sources)
