"""Recursive least squares with exponential forgetting, thesis Alg. 2."""

from __future__ import annotations

import numpy as np


class RLS:
    """Alg. 2: ``e = y - phi' theta``, ``L = C phi / (lambda + phi' C phi)``,
    ``theta += L e``, ``C = (C - L phi' C) / lambda``.

    The printed Alg. 2 omits the division of C by lambda; without it the algorithm is plain
    recursive least squares and forgets nothing, so we use the standard form (Navrátil 2007,
    the thesis's source [6]).  With ``lam = 1`` both coincide.

    Parameters
    ----------
    n : int
        Number of parameters.
    lam : float
        Forgetting factor in (0, 1]; the thesis uses 0.995-0.999.
    theta0 : (n,) array, optional
        Initial estimate (default zeros).
    P0 : float
        Initial covariance scale, ``C(0) = P0 I`` (> 0).
    """

    def __init__(self, n: int, lam: float = 0.998, theta0=None, P0: float = 1e4):
        if not 0 < lam <= 1:
            raise ValueError(f"lam must be in (0, 1], got {lam}")
        if not P0 > 0:
            raise ValueError(f"P0 must be > 0, got {P0}")
        self.lam = lam
        self.theta = np.zeros(n) if theta0 is None else np.array(theta0, dtype=float)
        if self.theta.shape != (n,):
            raise ValueError(f"theta0 must have shape ({n},)")
        self.C = P0 * np.eye(n)

    def update(self, phi, y: float) -> float:
        """One step with regressor ``phi`` and measured ``y``; returns the prediction error."""
        phi = np.asarray(phi, dtype=float)
        e = float(y - phi @ self.theta)
        Cphi = self.C @ phi
        L = Cphi / (self.lam + phi @ Cphi)
        self.theta = self.theta + L * e
        self.C = (self.C - np.outer(L, Cphi)) / self.lam
        self.C = 0.5 * (self.C + self.C.T)
        return e
