"""Where the drone sits on the pad's track in DESCEND, and what the pad filter believed.

    .venv/bin/python benchmarks/track_bias.py [SCENARIO] [SEEDS] [WORKERS] [--oracle]

Flies the MPC on seeds 0..SEEDS-1 of the scenario (default S2, ``experiments/s2_curves.toml``)
and prints, averaged over DESCEND and over the landings, in the pad's track frame (along its
velocity, and across it, + to the left): the true drone - pad offset, the estimate's error
of that offset, and the estimated pad velocity's error against the truth's; with the yaw rates
the filter and the drone had.  A mean offset across the track on a curve is a lag of the
pad's predicted velocity (S2 before the coordinated turn: -82 mm, the velocity -0.073 m/s).
``--oracle``: the true wind and ideal sensing (``s1_budget.py``'s rung 11).
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import mpc_landing.trials.simulated as loop
from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.control.mpc import LandingMPC
from mpc_landing.onboard.lander import Lander

_LOG: list = []
_step = LandingMPC.step


def _logged_step(self, t, st, ref):
    _LOG.append((t, *st.pad_velocity, st.pad_yaw_rate, st.yaw_rate))
    return _step(self, t, st, ref)


def _track_frame(v: np.ndarray, heading: np.ndarray) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.c_[c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]]


def _fly(job):
    sc, seed, oracle = job
    import s1_budget

    LandingMPC.step = _logged_step
    loop.SimWorld = s1_budget._RecordedWorld
    loop.Lander = s1_budget._OracleLander if oracle else Lander
    _LOG.clear()
    r = loop.run_landing(sc, "mpc", seed)
    states = [(t, s) for t, s, _ in r.states]
    begin = [t for t, s in states if s == "descend"]
    end = [t for t, s in states if s in ("final", "touchdown")]
    if not r.success or not begin or not end:
        return None
    log = np.array(_LOG)
    m = (log[:, 0] >= begin[-1]) & (log[:, 0] < end[-1])
    if not m.any():
        return None
    k = np.searchsorted(r.t, log[m, 0]).clip(0, len(r.t) - 1)
    pad_v = np.gradient(r.pad, r.t, axis=0)[k]
    heading = np.arctan2(pad_v[:, 1], pad_v[:, 0])
    true = (r.drone[:, :2] - r.pad[:, :2])[k]
    return (_track_frame(true, heading).mean(0),
            _track_frame(r.rel_est[k] - true, heading).mean(0),
            _track_frame(log[m, 1:3] - pad_v, heading).mean(0),
            float(log[m, 3].mean()), float(log[m, 4].mean()))


def main() -> None:
    ap = Parser(prog="track_bias", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s2_curves")
    ap.add_argument("seeds", type=count(), nargs="?", default=40)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--oracle", action="store_true",
                    help="the true wind in the lander and ideal sensing (s1_budget's rung 11)")
    args = ap.parse_args()
    import s1_budget

    sc = dataclasses.replace(args.scenario, **s1_budget.IDEAL) if args.oracle else args.scenario
    with ProcessPoolExecutor(args.workers) as pool:
        rows = [r for r in pool.map(_fly, [(sc, s, args.oracle) for s in range(args.seeds)])
                if r is not None]
    if not rows:
        ap.exit(1, "track_bias: no landing reached DESCEND and landed\n")
    off, est, vel = (np.array([r[i] for r in rows]) for i in range(3))
    print(f"{args.scenario.name}{' (oracle)' if args.oracle else ''}, MPC, {len(rows)} of "
          f"{args.seeds} landings, means over DESCEND, (along, across +left):")
    for label, (a, b), unit in (("drone - pad, true", 1000 * off.mean(0), "mm"),
                                ("its estimate's error", 1000 * est.mean(0), "mm")):
        print(f"  {label:22s} {a:7.1f} {b:7.1f} {unit}")
    a, b = vel.mean(0)
    print(f"  pad velocity's error   {a:7.3f} {b:7.3f} m/s")
    print(f"  yaw rate: the pad's estimate {np.mean([r[3] for r in rows]):.3f}, the drone's "
          f"{np.mean([r[4] for r in rows]):.3f} rad/s")


if __name__ == "__main__":
    main()
