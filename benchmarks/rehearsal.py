"""Rehearsed landings through both real links (the AR.Drone emulator as a child process on
loopback, the heliport firmware on the simulated MCU): N runs, seeds 0..N-1.

    .venv/bin/python benchmarks/rehearsal.py [N] [SCENARIO] [LOGDIR]   (the issue's: N = 20)

Prints one JSON line per run and the totals: landings with measured centering (Wilson 95 %),
the touchdown error from the emulator's truth, frame arrival -> command sent (median, p99,
pooled over the runs), the command period (median, p1, p99, and the share within 5 ms of the
control period), and each run's flight log replayed bit for bit.
"""

import json
import os
import sys
import tempfile

import numpy as np

from mpc_landing.flightlog import replay
from mpc_landing.stats import wilson_interval
from mpc_landing.vehicle.rehearsal import rehearse


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    scenario = sys.argv[2] if len(sys.argv) > 2 else "s0_calm"
    keep = sys.argv[3] if len(sys.argv) > 3 else None  # keep the flight logs there
    ok, errors, lat, per, replays = 0, [], [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = keep or tmp
        for seed in range(n):
            r = rehearse(scenario, seed, address="127.0.0.2", log_dir=tmp)
            t = r.trial
            good = t.success and t.centering == "measured"
            ok += good
            if r.error_m is not None:
                errors.append(r.error_m)
            lat += t.latencies_s
            per += t.command_periods_s
            rp = replay(r.log)
            same = rp.identical == rp.steps and rp.events_identical
            replays += same
            s = t.summary()
            print(json.dumps({"seed": seed, "success": t.success, "centering": t.centering,
                              "failure": t.failure, "touchdown_error_m": r.error_m,
                              "latency_median_ms": 1e3 * s["latency_median_s"],
                              "latency_p99_ms": 1e3 * s["latency_p99_s"],
                              "replay_identical": f"{rp.identical}/{rp.steps}",
                              "stops": s["stops"]}), flush=True)
    lat_ms, per_ms = 1e3 * np.array(lat), 1e3 * np.array(per)
    lo, hi = wilson_interval(ok, n)
    print(json.dumps({
        "machine": f"{os.cpu_count()} cores", "scenario": scenario, "runs": n,
        "landed_measured": ok, "wilson95": [round(lo, 3), round(hi, 3)],
        "touchdown_error_median_mm": round(1e3 * float(np.median(errors)), 1),
        "touchdown_error_p95_mm": round(1e3 * float(np.percentile(errors, 95)), 1),
        "latency_median_ms": round(float(np.median(lat_ms)), 2),
        "latency_p99_ms": round(float(np.percentile(lat_ms, 99)), 2),
        "latency_over_30ms": int((lat_ms > 30).sum()), "fixes": len(lat_ms),
        "period_median_ms": round(float(np.median(per_ms)), 2),
        "period_p1_ms": round(float(np.percentile(per_ms, 1)), 2),
        "period_p99_ms": round(float(np.percentile(per_ms, 99)), 2),
        "period_within_5ms_of_33": round(float(np.mean(np.abs(per_ms - 33.0) <= 5.0)), 4),
        "replays_bit_for_bit": f"{replays}/{n}"}))


if __name__ == "__main__":
    main()
