"""How much tilt holding position in S1's gusts asks for, and what that buys, without limits.

    .venv/bin/python benchmarks/s1_tilt_demand.py [--scenario s1_wind]

One horizontal axis of the design model (the thesis's x axis in SI, the MPC's sample time),
the scenario's command delay as a chain of pending commands, and its Gauss-Markov gust (std
``gust_std``, correlation time ``gust_tau``) entering through the drag.  The LQ with the
MPC's weights on the deviations from the steady tilt that holds against the air velocity
(as the offset-free MPC weighs them), knowing the whole state and the gust, and no tilt limit.
Per weight set: the stationary position std and the radial p95 it implies (two axes alike:
Rayleigh, 2.45 sigma), and the tilt command's std with the share of time it would exceed the
scenario's tilt limit (zero-mean Gaussian; the steady cross wind adds to it on one axis).
The closed form (discrete Lyapunov equation) is checked by simulating the same loop.
"""

import dataclasses
import math

import numpy as np
import scipy.linalg
from scipy.stats import norm

from mpc_landing.cli.common import Parser, scenario
from mpc_landing.control.mpc import MPCSettings
from mpc_landing.model import THESIS_P, x_axis_model
from mpc_landing.world.scenario import Scenario


def closed_loop(sc: Scenario, mpc: MPCSettings):
    """``(Acl, K, W, n)``: the LQ loop on [tilt, v, p, w, pending commands], its gain, the
    process noise covariance, the state size."""
    m = x_axis_model(THESIS_P).resample(mpc.Ts)
    f00, f10, f11, g0 = m.F[0, 0], m.F[1, 0], m.F[1, 1], m.G[0, 0]
    d = int(round(sc.command_delay / mpc.Ts))
    a = math.exp(-mpc.Ts / sc.gust_tau)
    n = 4 + d
    F, G = np.zeros((n, n)), np.zeros((n, 1))
    F[0, 0], F[1, 0], F[1, 1], F[1, 3] = f00, f10, f11, 1.0 - f11
    F[2, 1], F[2, 2], F[3, 3] = mpc.Ts, 1.0, a
    if d:
        F[0, 4] = g0  # the oldest pending command is applied
        for i in range(4, n - 1):
            F[i, i + 1] = 1.0
        G[n - 1, 0] = 1.0
    else:
        G[0, 0] = g0
    k = (1.0 - f11) / f10  # rad per m/s: the tilt that holds against the air velocity
    C, D = np.zeros((4, n)), np.zeros((4, 1))
    C[0, 0], C[0, 3], C[1, 1], C[2, 2], C[3, 3], D[3, 0] = 1.0, k, 1.0, 1.0, k, 1.0
    Wz = np.diag([mpc.q_tilt, mpc.q_vel, mpc.q_pos, mpc.r_tilt])
    Q, R, S = C.T @ Wz @ C, D.T @ Wz @ D, C.T @ Wz @ D
    P = scipy.linalg.solve_discrete_are(F, G, Q, R, s=S)
    K = np.linalg.solve(G.T @ P @ G + R, G.T @ P @ F + S.T)
    W = np.zeros((n, n))
    W[3, 3] = sc.gust_std ** 2 * (1.0 - a * a)
    return F - G @ K, K, W, n


def stationary(sc: Scenario, mpc: MPCSettings) -> tuple[float, float]:
    """Position std (m) and tilt command std (rad), closed form."""
    Acl, K, W, _ = closed_loop(sc, mpc)
    X = scipy.linalg.solve_discrete_lyapunov(Acl, W)
    return math.sqrt(X[2, 2]), math.sqrt(float((K @ X @ K.T)[0, 0]))


def simulated(sc: Scenario, mpc: MPCSettings, steps: int = 200_000, seed: int = 0):
    """The same two figures from a simulated run (the first 10 % dropped)."""
    Acl, K, W, n = closed_loop(sc, mpc)
    rng = np.random.default_rng(seed)
    b = math.sqrt(W[3, 3])
    x = np.zeros(n)
    p, u = np.empty(steps), np.empty(steps)
    for i in range(steps):
        u[i] = -(K @ x)[0]
        p[i] = x[2]
        x = Acl @ x
        x[3] += b * rng.standard_normal()
    k0 = steps // 10
    return float(p[k0:].std()), float(u[k0:].std())


def main() -> None:
    ap = Parser(prog="s1_tilt_demand", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=scenario, default="s1_wind")
    sc = ap.parse_args().scenario
    base = MPCSettings()
    lim = sc.tilt_max
    rayleigh95 = math.sqrt(-2.0 * math.log(0.05))
    print(f"{sc.name}: gust std {sc.gust_std} m/s, tau {sc.gust_tau} s, command delay "
          f"{sc.command_delay} s, tilt limit {math.degrees(lim):.0f} deg; no limit in the loop")
    print(f"{'q_pos':>6} {'r_tilt':>6} {'position std':>13} {'p95 radial':>11} "
          f"{'tilt cmd std':>13} {'beyond limit':>13} {'simulated std (pos, cmd)':>26}")
    for q_pos, r_tilt in ((base.q_pos, base.r_tilt), (4 * base.q_pos, base.r_tilt),
                          (16 * base.q_pos, base.r_tilt), (base.q_pos, base.r_tilt / 10)):
        mpc = dataclasses.replace(base, q_pos=q_pos, r_tilt=r_tilt)
        sp, su = stationary(sc, mpc)
        msp, msu = simulated(sc, mpc)
        print(f"{q_pos:6.0f} {r_tilt:6.1f} {1e3 * sp:10.1f} mm {1e3 * rayleigh95 * sp:8.0f} mm "
              f"{math.degrees(su):10.1f} deg {100 * 2 * norm.sf(lim / su):11.0f} % "
              f"{1e3 * msp:13.1f} mm, {math.degrees(msu):4.1f} deg")


if __name__ == "__main__":
    main()
