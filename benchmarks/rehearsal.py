"""Rehearsed landings through the real links (the vehicle emulator as a child process on
loopback, the heliport firmware on the simulated MCU): N runs, seeds 0..N-1.

    .venv/bin/python benchmarks/rehearsal.py [N] [SCENARIO] [LOGDIR]
        [--vehicle ardrone|px4|ardupilot] [--mode offboard|target]      (the issues': N = 20)
        [--video-late S] [--no-latency-search]

Prints one JSON line per run and the totals: landings with measured centering (Wilson 95 %),
the touchdown error from the emulator's truth, frame arrival -> command sent (median, p99,
pooled over the runs), the command (setpoint) period (median, p1, p99, its p99 jitter
|period - dt|, the share within 5 ms of the control period), each offboard run's flight log
replayed bit for bit, and in target mode the LANDING_TARGET errors against the truth (all,
and those sent with the vehicle within 0.4 m of the pad: the pad in its camera's view).
"""

import json
import os
import tempfile

import numpy as np

from mpc_landing.cli.common import Parser, count, number, scenario
from mpc_landing.trials.flightlog import replay
from mpc_landing.stats import wilson_interval
from mpc_landing.trials.live import TrialSettings
from mpc_landing.trials.rehearsal import rehearse


def _scenario_path(text: str) -> str:
    """The scenario as given (the emulator loads it too), checked here first."""
    scenario(text)
    return text


def main() -> None:
    ap = Parser(prog="rehearsal", description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=count(1, 10**5), default=20)
    ap.add_argument("scenario", nargs="?", type=_scenario_path, default="s0_calm")
    ap.add_argument("logdir", nargs="?", help="keep the flight logs there")
    ap.add_argument("--vehicle", default="ardrone", choices=("ardrone", "px4", "ardupilot"))
    ap.add_argument("--mode", default="offboard", choices=("offboard", "target"))
    ap.add_argument("--max-distance", type=number(0.0, 100.0, "m"), default=4.0)
    ap.add_argument("--video-late", type=number(0.0, 1.0, "s", low_open=False), default=0.0,
                    help="the emulator's camera this much later than the scenario's latency, "
                         "which the link assumes (the lander's latency search finds it)")
    ap.add_argument("--no-latency-search", action="store_true",
                    help="the lander takes the link's frame stamps as exact")
    args = ap.parse_args()
    n, address = args.n, "127.0.0.2" if args.vehicle == "ardrone" else "127.0.0.3"
    settings = TrialSettings(max_distance=args.max_distance,
                             **({"latency_search": ()} if args.no_latency_search else {}))
    ok, errors, lat, per, replays, targets = 0, [], [], [], 0, []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = args.logdir or tmp
        for seed in range(n):
            r = rehearse(args.scenario, seed, address=address, log_dir=tmp, settings=settings,
                         vehicle=args.vehicle, mode=args.mode, video_late=args.video_late)
            t = r.trial
            good = t.success and t.centering == "measured"
            ok += good
            if r.error_m is not None:
                errors.append(r.error_m)
            lat += t.latencies_s
            per += t.command_periods_s
            row = {"seed": seed, "success": t.success, "centering": t.centering,
                   "failure": t.failure, "touchdown_error_m": r.error_m}
            s = t.summary()
            if s["latency_median_s"] is not None:
                row.update(latency_median_ms=1e3 * s["latency_median_s"],
                           latency_p99_ms=1e3 * s["latency_p99_s"])
            if args.mode == "offboard":
                rp = replay(r.log)
                replays += rp.identical == rp.steps and rp.events_identical
                row["replay_identical"] = f"{rp.identical}/{rp.steps}"
            if r.targets is not None and r.targets["errors_m"]:
                e = r.targets["errors_m"]
                targets += zip(e, r.targets["distances_m"])
                row.update(targets=len(e), target_error_median_mm=1e3 * np.median(e))
            row["stops"] = s["stops"]
            print(json.dumps(row), flush=True)
    lat_ms, per_ms = 1e3 * np.array(lat), 1e3 * np.array(per)
    lo, hi = wilson_interval(ok, n)
    dt_ms = 1e3 * settings.dt

    def pct(v, q):
        return round(float(np.percentile(v, q)), 2) if len(v) else None

    out = {"machine": f"{os.cpu_count()} cores", "vehicle": args.vehicle, "mode": args.mode,
           "scenario": args.scenario, "video_late_s": args.video_late,
           "latency_search": not args.no_latency_search, "runs": n, "landed_measured": ok,
           "wilson95": [round(lo, 3), round(hi, 3)],
           "touchdown_error_median_mm": pct(1e3 * np.array(errors), 50),
           "touchdown_error_p95_mm": pct(1e3 * np.array(errors), 95),
           "latency_median_ms": pct(lat_ms, 50), "latency_p99_ms": pct(lat_ms, 99),
           "latency_over_30ms": int((lat_ms > 30).sum()), "fixes": len(lat_ms),
           "period_median_ms": pct(per_ms, 50), "period_p1_ms": pct(per_ms, 1),
           "period_p99_ms": pct(per_ms, 99),
           "rate_hz": round(1e3 / float(np.median(per_ms)), 2) if len(per_ms) else None,
           "period_jitter_p99_ms": pct(np.abs(per_ms - dt_ms), 99),
           "period_within_5ms": round(float(np.mean(np.abs(per_ms - dt_ms) <= 5.0)), 4)
           if len(per_ms) else None}
    if args.mode == "offboard":
        out["replays_bit_for_bit"] = f"{replays}/{n}"
    if targets:
        e, d = 1e3 * np.array([x for x, _ in targets]), np.array([x for _, x in targets])
        near = e[d < 0.4]  # (the pad in the camera's view: the vehicle within 0.4 m of it)
        out.update(landing_targets=len(e), target_error_median_mm=pct(e, 50),
                   target_error_p95_mm=pct(e, 95), targets_in_view=len(near),
                   in_view_error_median_mm=pct(near, 50), in_view_error_p95_mm=pct(near, 95))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
