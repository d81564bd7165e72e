"""The heliport's geometry that the lander and the simulated world share: the pad's height
and the working space of the centering (Table 2, recomputed by the centering physics).
Pure: no serial port, no MuJoCo."""

from __future__ import annotations

import math

import numpy as np

from ..units import fold_quarter

PAD_HEIGHT = 0.35  # m, the pad's top above the floor (on the ground robot)

# Working space (hull centre, half side, m) per yaw offset (deg), from the centering physics
# with the thesis's sequence (mpc-landing heliport workspace); beyond the last bin: no-go.
WORKSPACE_HALF = ((0.0, 0.197), (10.0, 0.162), (20.0, 0.138), (30.0, 0.134))


def workspace_half_side(yaw_offset: float) -> float:
    """Half side (m) of the working space for a yaw offset (rad, folded by the hull's 90 deg
    symmetry); 0 beyond 30 deg."""
    a = abs(math.degrees(fold_quarter(yaw_offset)))
    ys, ds = zip(*WORKSPACE_HALF)
    return 0.0 if a > ys[-1] else float(np.interp(a, ys, ds))
