"""mpc_landing: landing an AR.Drone-class quadcopter on a cooperative heliport.

Starts from M. Blaha, *Mobile heliport for the AR.Drone quadcopter*, CTU Prague 2012.
"""

__version__ = "0.1.0"

from pathlib import Path as _Path

DATA = _Path(__file__).resolve().parent / "data"  # package data (data/README.md: sources)
