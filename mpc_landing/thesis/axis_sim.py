"""Single-axis closed-loop simulation on a design model (the thesis's Matlab experiments).

The loop is the same for every controller: ``u = controller.step(t, y, r)``, then the plant
advances.  ``command_delay`` whole samples of transport delay sit between the controller and
the plant.  Used by :mod:`mpc_landing.reproduce` and the tests; the full four-axis loop with the
truth plant lives in :mod:`mpc_landing.world.plant`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..model import AxisModel


@dataclass(frozen=True)
class AxisResponse:
    """Time series of one simulation: ``t`` (s), ``r``, ``y``, ``u`` and the state ``x``."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x: np.ndarray  # (steps, n) for state-space plants, (steps, 1) for ARX plants

    def to_dict(self) -> dict:
        return {"t": self.t.tolist(), "r": self.r.tolist(), "y": self.y.tolist(),
                "u": self.u.tolist()}


def _reference(reference, steps):
    r = np.asarray(reference(np.arange(steps)) if callable(reference) else reference,
                   dtype=float)
    return np.broadcast_to(r, (steps,)).copy()


def simulate_state_space(model: AxisModel, controller, reference, steps: int, x0=None,
                         command_delay: int = 0, u_limits=(-np.inf, np.inf)) -> AxisResponse:
    """Closed loop on ``model``: the controller measures the full state ``x(k)``."""
    r = _reference(reference, steps)
    x = np.zeros(model.n) if x0 is None else np.array(x0, dtype=float)
    pipe = deque([0.0] * command_delay)
    X, U = np.zeros((steps, model.n)), np.zeros(steps)
    controller.reset(0.0, x, 0.0)
    for k in range(steps):
        X[k] = x
        U[k] = controller.step(k * model.Ts, x, r[k])
        pipe.append(U[k])
        x = model.step(x, float(np.clip(pipe.popleft(), *u_limits)))
    return AxisResponse(np.arange(steps) * model.Ts, r, X @ model.C[0], U, X)


def simulate_arx(A, B, controller, reference, steps: int, Ts: float = 1.0,
                 B_of_k=None) -> AxisResponse:
    """Closed loop on ``A(z^-1) y = B(z^-1) u``; ``B_of_k(k)`` may vary the numerator."""
    A = np.asarray(A, dtype=float)
    r = _reference(reference, steps)
    n = len(A) - 1
    y, u = np.zeros(steps + n), np.zeros(steps + n)
    controller.reset(0.0, np.zeros(1), 0.0)
    for k in range(steps):
        i = k + n
        Bk = np.asarray(B if B_of_k is None else B_of_k(k), dtype=float)
        y[i] = -A[1:] @ y[i - 1::-1][:n] + Bk[1:] @ u[i - 1::-1][:len(Bk) - 1]
        u[i] = controller.step(k * Ts, np.array([y[i]]), r[k])
    return AxisResponse(np.arange(steps) * Ts, r, y[n:], u[n:], y[n:, None])
