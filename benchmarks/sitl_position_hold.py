"""A SITL autopilot's own position hold (issue 32): after its take-off to 2 m, an offboard
position setpoint (ArduPilot GUIDED, PX4 OFFBOARD) stepped 1 m east, held for ``--seconds``;
SITL's truth and the EKF's local position against the goal: the overshoot, and the swing
about the goal in the second half (peak to peak).  What the autopilot's own precision landing
flies on, apart from any estimator that feeds it.

    PX4_SITL=/path/to/px4-sitl/bin/px4 .venv/bin/python benchmarks/sitl_position_hold.py \\
        --vehicle px4-sitl [--speedup 2] [--defaults] [--json F]

``--defaults``: the autopilot's own parameters (not the trial's limits and failsafes).
On PX4 1.17 SIH (speed-up 2) both ways swung +-0.3-0.7 m with a period of about 10 s.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from mpc_landing.cli.common import Parser, number

VEHICLES = ("ardupilot-sitl", "px4-sitl")
HEIGHT = 2.0  # m


def main(argv=None) -> int:
    ap = Parser(prog="sitl_position_hold", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=VEHICLES, default="px4-sitl")
    ap.add_argument("--speedup", type=number(1.0, 50.0, low_open=False), default=2.0)
    ap.add_argument("--instance", type=int, default=4)
    ap.add_argument("--step", type=number(0.1, 10.0), default=1.0, help="m east")
    ap.add_argument("--seconds", type=number(5.0, 120.0), default=24.0,
                    help="of the autopilot's time after the step")
    ap.add_argument("--defaults", action="store_true",
                    help="leave the autopilot's own parameters (no trial limits)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    from mpc_landing.links.mavlink.client import MavlinkVehicle
    from mpc_landing.messages import Limits, TargetSetpoint
    from mpc_landing.units import ned_to_enu
    from mpc_landing.world.sitl import SitlError, SitlProcess, kind_of, wait_for
    from mpc_landing.world.sitl_world import SitlTruth

    truth_rows: list = []
    try:
        proc = SitlProcess(a.vehicle, None, a.speedup, a.instance, {})
    except SitlError as exc:
        print(f"sitl_position_hold: {exc}", file=sys.stderr)
        return 2
    drone = MavlinkVehicle(proc.lander_endpoint, target_mode=True, clock="autopilot",
                           takeoff_altitude=HEIGHT)
    truth = SitlTruth(proc.truth_endpoint, kind_of(a.vehicle).autopilot,
                      lambda s: truth_rows.append((s.t, s.x, s.y, s.z)), proc.truth_peer)
    rows = []  # (t, goal e, goal n, ekf e, ekf n)
    try:
        truth.start()
        proc.start()
        drone.connect(60.0)
        wait_for(lambda: truth.prearm_ok, 120.0, "pre-arm checks passing", proc)
        if not a.defaults:
            drone.setup(Limits())
        drone.takeoff()
        deadline = time.monotonic() + 60.0
        while drone.own_altitude() < 0.9 * HEIGHT and time.monotonic() < deadline:
            time.sleep(0.05)
        n0, e0, _ = drone.telemetry.position_ned
        t_step = drone.now() + 3.0  # (3 s holding the start first)
        t_end = t_step + a.seconds
        wall_end = time.monotonic() + 4.0 * (t_end - drone.now()) / a.speedup + 30.0
        while drone.now() < t_end and time.monotonic() < wall_end:
            t = drone.now()
            n, e, _ = drone.telemetry.position_ned
            ge, gn = e0 + (a.step if t >= t_step else 0.0), n0
            drone.send(TargetSetpoint("goto", (ge - e, gn - n), 0.0, 0.0, HEIGHT))
            rows.append((t, ge, gn, e, n))
            time.sleep(1.0 / 30.0 / a.speedup)
    except SitlError as exc:
        print(f"sitl_position_hold: {exc}", file=sys.stderr)
        return 2
    finally:
        drone.close()
        truth.close()
        proc.stop()
    r = np.array(rows, dtype=float)
    tr = np.array(truth_rows, dtype=float)
    after = r[:, 0] >= t_step
    if after.sum() < 30 or len(tr) < 30:
        print("sitl_position_hold: too few samples after the step", file=sys.stderr)
        return 2
    t = r[after, 0]
    # the truth in the EKF's frame: its offset at the step (the frames' origins differ)
    k = np.searchsorted(r[:, 0], t_step)
    off_e = r[k, 3] - np.interp(r[k, 0], tr[:, 0], tr[:, 1])
    off_n = r[k, 4] - np.interp(r[k, 0], tr[:, 0], tr[:, 2])
    true_e = np.interp(t, tr[:, 0], tr[:, 1]) + off_e
    true_n = np.interp(t, tr[:, 0], tr[:, 2]) + off_n
    ge, gn = r[after, 1], r[after, 2]
    late = t >= t_step + a.seconds / 2
    out = {"vehicle": a.vehicle, "speedup": a.speedup, "parameters": "defaults" if a.defaults
           else "trial", "step_m": a.step, "seconds": a.seconds}
    for name, e, n in (("truth", true_e, true_n), ("ekf", r[after, 3], r[after, 4])):
        de, dn = e - ge, n - gn
        out[name] = {"overshoot_m": float(max(0.0, np.max(e - ge))),
                     "late_swing_east_m": float(np.ptp(de[late])),
                     "late_swing_north_m": float(np.ptp(dn[late])),
                     "late_rms_m": float(np.sqrt(np.mean(de[late] ** 2 + dn[late] ** 2)))}
    print(f"{a.vehicle} x{a.speedup:g}, {out['parameters']} parameters: a {a.step:g} m step "
          f"east, {a.seconds:g} s")
    for name in ("truth", "ekf"):
        v = out[name]
        print(f"  {name:<5} overshoot {v['overshoot_m']:.2f} m; second half: swing east "
              f"{v['late_swing_east_m']:.2f} m, north {v['late_swing_north_m']:.2f} m "
              f"(peak to peak), rms off the goal {v['late_rms_m']:.2f} m")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
