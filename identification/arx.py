"""ARX models (eq. 19-23) and their batch least-squares fit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArxModel:
    """``A(z^-1) y = B(z^-1) u`` with ``A = [1, a1..a_na]`` and ``B = [0, b1..b_nb]``."""

    a: tuple[float, ...]  # a1..a_na
    b: tuple[float, ...]  # b1..b_nb

    @property
    def A(self) -> np.ndarray:
        return np.concatenate([[1.0], self.a])

    @property
    def B(self) -> np.ndarray:
        return np.concatenate([[0.0], self.b])

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector of eq. (22)."""
        return np.concatenate([self.a, self.b])

    @classmethod
    def from_theta(cls, theta, na: int) -> "ArxModel":
        theta = np.ravel(theta)
        return cls(tuple(float(v) for v in theta[:na]), tuple(float(v) for v in theta[na:]))

    def simulate(self, u) -> np.ndarray:
        """Noise-free output for input ``u`` (zero initial conditions)."""
        from scipy.signal import lfilter

        return lfilter(self.B, self.A, np.asarray(u, dtype=float))


def regressor(y, u, k: int, na: int, nb: int) -> np.ndarray:
    """phi(k-1) of eq. (23): ``[-y(k-1)..-y(k-na), u(k-1)..u(k-nb)]`` (zeros before k=0)."""
    ys = [-(y[k - i] if k - i >= 0 else 0.0) for i in range(1, na + 1)]
    us = [(u[k - i] if k - i >= 0 else 0.0) for i in range(1, nb + 1)]
    return np.array(ys + us, dtype=float)


def fit_arx(u, y, na: int, nb: int) -> ArxModel:
    """Batch least squares on eq. (21) over all samples with a full regressor."""
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    start = max(na, nb)
    Phi = np.array([regressor(y, u, k, na, nb) for k in range(start, len(y))])
    theta, *_ = np.linalg.lstsq(Phi, y[start:], rcond=None)
    return ArxModel.from_theta(theta, na)
