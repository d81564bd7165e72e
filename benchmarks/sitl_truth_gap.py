"""What the lander is told against what SITL's truth says (issue 32): one offboard landing on
a SITL autopilot, the truth recorded beside the flight log, and per quantity the gap
between the autopilot's telemetry (the navdata the lander flies on: attitude, the EKF's
velocity turned into the body frame, the height) and the simulation's own state, while
airborne (above 0.5 m): mean, standard deviation and rms, and the lag that minimises it.

    PX4_SITL=/path/to/px4-sitl/bin/px4 .venv/bin/python benchmarks/sitl_truth_gap.py \\
        --vehicle px4-sitl [--seed 0] [--json F]

On PX4 1.17 SIH (seed 0) this measured the EKF's velocity 0.34 m/s rms off the truth (east),
correlated over seconds, against a pad estimator that assumes 0.05 m/s of white error.
"""

from __future__ import annotations

import json
import sqlite3
import sys
import tempfile
from pathlib import Path

import numpy as np

from mpc_landing.cli.common import Parser, number

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "experiments" / "sitl_standing.toml"
VEHICLES = ("ardupilot-sitl", "px4-sitl")


def gaps(truth: np.ndarray, steps: np.ndarray) -> dict:
    """``truth`` rows (t, x, y, z, roll, pitch, yaw, vx, vy, vz: ENU, FLU), ``steps`` rows
    (t, roll, pitch, yaw, vbx, vby, altitude) -> per quantity its gap's statistics."""
    t = steps[:, 0]
    at = lambda col, lag=0.0: np.interp(t + lag, truth[:, 0], truth[:, col])  # noqa: E731
    yaw_t = np.unwrap(truth[:, 6])
    c, s = np.cos(steps[:, 3]), np.sin(steps[:, 3])
    ve, vn = c * steps[:, 4] - s * steps[:, 5], s * steps[:, 4] + c * steps[:, 5]
    air = steps[:, 6] > 0.5
    out = {}
    for name, told, col in (("roll_rad", steps[:, 1], 4), ("pitch_rad", steps[:, 2], 5),
                            ("velocity_east_m_s", ve, 7), ("velocity_north_m_s", vn, 8),
                            ("height_m", steps[:, 6], 3)):
        d = told - at(col)
        best = min((float(np.sqrt(np.mean((told - at(col, lag))[air] ** 2))), float(lag))
                   for lag in np.arange(-0.5, 0.501, 0.02))
        out[name] = {"mean": float(d[air].mean()), "std": float(d[air].std()),
                     "rms": float(np.sqrt(np.mean(d[air] ** 2))), "best_lag_s": best[1],
                     "rms_at_best_lag": best[0]}
    dy = (steps[:, 3] - np.interp(t, truth[:, 0], yaw_t) + np.pi) % (2 * np.pi) - np.pi
    out["yaw_rad"] = {"mean": float(dy[air].mean()), "std": float(dy[air].std()),
                      "rms": float(np.sqrt(np.mean(dy[air] ** 2)))}
    return out


def main(argv=None) -> int:
    ap = Parser(prog="sitl_truth_gap", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=VEHICLES, default="px4-sitl")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speedup", type=number(0.0, 100.0), default=5.0)
    ap.add_argument("--instance", type=int, default=0, help="the SITL's instance (its ports)")
    ap.add_argument("--velocity-tau", type=number(0.0, 10.0, "s", low_open=False), default=None,
                    help="the link's velocity aid (s; 0: the EKF's velocity alone)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from mpc_landing.model import VehicleModel
    from mpc_landing.trials.sitl import rehearse_sitl
    from mpc_landing.world.sitl import SitlError

    model = VehicleModel.load(ROOT / "experiments" / "models" / f"{args.vehicle}.toml")
    rows = []
    with tempfile.TemporaryDirectory() as logs:
        try:
            r = rehearse_sitl(args.vehicle, SCENARIO, seed=args.seed, speedup=args.speedup,
                              model=model, log_dir=logs, velocity_tau=args.velocity_tau,
                              instance=args.instance,
                              observe=lambda s: rows.append(
                                  (s.t, s.x, s.y, s.z, s.roll, s.pitch, s.yaw, s.vx, s.vy,
                                   s.vz)))
        except SitlError as exc:
            print(f"sitl_truth_gap: {exc}", file=sys.stderr)
            return 2
        db = sqlite3.connect(r.log)
        steps = np.array(db.execute("select t, roll, pitch, yaw, vbx, vby, altitude from "
                                    "steps").fetchall(), dtype=float)
        db.close()
    out = {"vehicle": args.vehicle, "seed": args.seed, "landed": bool(r.trial.success),
           "failure": r.trial.failure, "truth_samples": len(rows), "steps": len(steps),
           "gaps": gaps(np.array(rows, dtype=float), steps)}
    print(f"{args.vehicle}, seed {args.seed}: landed {out['landed']} ({out['failure']}); "
          f"{len(rows)} truth samples, {len(steps)} steps; telemetry - truth, airborne:")
    for name, g in out["gaps"].items():
        lag = f", best lag {g['best_lag_s']:+.2f} s rms {g['rms_at_best_lag']:.3f}" \
            if "best_lag_s" in g else ""
        print(f"  {name:20s} mean {g['mean']:+.3f} std {g['std']:.3f} rms {g['rms']:.3f}{lag}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
