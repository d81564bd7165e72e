"""Landings on real autopilots in SITL (issue 32): per autopilot, the MPC and the LQ flying
offboard on the vehicle's identified model, and the autopilot's own precision landing fed by
the same estimator (target mode), on the standing pad or on ArduPilot's moving deck
(``--scenario experiments/sitl_deck.toml``); each cell seeded landings with its
success rate (Wilson 95 %), the touchdown error median and p95 from SITL's truth, the time to
land, the failures counted, each landing's error beside what the lander believed at its
contact (and whether FINAL came first), how high the hull rose after its touchdown (SITL's
truth; the landings that rose 0.5 m or more are counted), and the loop's command period (p95,
in the autopilot's time: 33 ms when the loop keeps up with the simulation; PX4 SITL at
speed-up 5 on 2 cores it did not).

    ARDUPILOT_SITL=/path/to/arducopter PX4_SITL=/path/to/px4-sitl/bin/px4 \\
        .venv/bin/python benchmarks/sitl_landings.py --runs 20 [--autopilots ardupilot-sitl]
        [--json docs/sitl_landings.json] [--latency-search S]

The autopilots run side by side (one process each, their own ports); a cell's landings one
after the other.  On a 2-core machine run one autopilot at a time, and PX4 at ``--speedup 2``:
at 5 its SIH took 0.6-0.9 of a core and the lander's loop fell behind (8 MPC landings: 0
landed at 5, 6 at 3, 7 at 2).  The models are experiments/models/<autopilot>.toml (``mpc-landing identify``).
``--latency-search S``: the most camera latency beyond the fixes' stamps the lander looks for
(the trial's 0.5 s by default; 0 takes the stamps as exact).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "experiments" / "sitl_standing.toml"
CELLS = (("mpc", "offboard"), ("lqr", "offboard"), ("mpc", "target"))  # --cells: also lqr-i


def run_cell(kind: str, controller: str, mode: str, runs: int, seed0: int,
             speedup: float, instance: int = 0, scenario: Path = SCENARIO,
             camera: str = "model", gust_std: float | None = None,
             latency_search: float | None = None) -> dict:
    from mpc_landing.model import VehicleModel
    from mpc_landing.onboard.latency import default_extras
    from mpc_landing.stats import failure_kind
    from mpc_landing.trials.live import TrialSettings
    from mpc_landing.trials.sitl import rehearse_sitl

    model = VehicleModel.load(ROOT / "experiments" / "models" / f"{kind}.toml")
    changes = {} if gust_std is None else {"wind_gust_std": gust_std}
    if latency_search is not None:
        changes["latency_search"] = default_extras(largest=latency_search) \
            if latency_search > 0 else ()
    rows = []
    for i in range(runs):
        t0 = time.monotonic()
        heights = []  # (SITL's time, its truth's height), for a climb after the touchdown
        try:
            r = rehearse_sitl(kind, scenario, seed0 + i, controller, mode, speedup=speedup,
                              model=model, instance=instance, camera=camera,
                              settings=TrialSettings(**changes) if changes else None,
                              observe=lambda sample: heights.append((sample.t, sample.z)))
            ok, err, fail = r.trial.success, r.error_m, r.trial.failure
            states = r.trial.states
            t_land = next((t for t, st, _ in states if st == "touchdown"), None)
            t_start = states[0][0] if states else None
            dur = None if t_land is None or t_start is None else t_land - t_start
            per = r.trial.command_periods_s  # (in the autopilot's time: the loop kept up?)
            period = float(np.percentile(per, 95)) if len(per) else None
            # what the lander believed at its contact, and whether FINAL came before it
            believed = None if t_land is None or not len(r.trial.t) else float(np.hypot(
                *r.trial.rel_est[min(int(np.searchsorted(r.trial.t, t_land)),
                                     len(r.trial.t) - 1)]))
            final = any(st == "final" for _, st, _ in states)
            td = r.touchdown  # (SITL's truth: where the hull came down, m)
            at = None if not td else (float(td["x"]), float(td["y"]))
            # how high the hull rose after it (PX4 1.17 SIH's land mode, asked for at the
            # impact, climbed to 12 m: VehicleModel.touchdown_settle)
            rose = None if not td else max((z for t, z in heights if t > td["t"]),
                                           default=0.0)
        except Exception as exc:  # noqa: BLE001 - a landing that could not run counts, named
            ok, err, fail, dur = False, None, f"{type(exc).__name__}: {exc}", None
            period, believed, final, at, rose = None, None, False, None, None
        rows.append({"seed": seed0 + i, "success": bool(ok), "error_m": err,
                     "touchdown_xy_m": at, "believed_at_contact_m": believed, "via_final": final,
                     "rose_after_touchdown_m": rose,
                     "time_to_land_s": dur, "failure": fail, "command_period_p95_s": period,
                     "wall_s": time.monotonic() - t0})
        print(f"{kind} {controller} {mode} seed {seed0 + i}: {'ok' if ok else 'FAIL'} "
              f"err {'-' if err is None else f'{1000 * err:.0f} mm'}"
              f"{'' if at is None else f' at ({at[0]:+.2f}, {at[1]:+.2f}) m'} "
              f"(believed {'-' if believed is None else f'{1000 * believed:.0f} mm'}"
              f"{', via FINAL' if final else ''}) "
              f"{'' if rose is None or rose < 0.5 else f'ROSE to {rose:.1f} m after it '}"
              f"{'' if ok else fail}", flush=True)
    n_ok = sum(r["success"] for r in rows)
    from mpc_landing.stats import wilson_interval

    lo, hi = wilson_interval(n_ok, len(rows))
    errs = [r["error_m"] for r in rows if r["success"] and r["error_m"] is not None]
    times = [r["time_to_land_s"] for r in rows if r["success"] and r["time_to_land_s"]]
    periods = [r["command_period_p95_s"] for r in rows if r["command_period_p95_s"]]
    return {"autopilot": kind, "scenario": scenario.stem, "camera": camera,
            "wind_gust_std": gust_std, "controller": controller if mode == "offboard" else
            "autopilot precision landing", "mode": mode, "runs": len(rows), "success": n_ok,
            "wilson95": [lo, hi],
            "error_median_m": float(np.median(errs)) if errs else None,
            "error_p95_m": float(np.percentile(errs, 95)) if errs else None,
            "time_to_land_median_s": float(np.median(times)) if times else None,
            "command_period_p95_median_s": float(np.median(periods)) if periods else None,
            "rose_after_touchdown": sum(1 for r in rows
                                        if (r["rose_after_touchdown_m"] or 0.0) >= 0.5),
            "failures": dict(Counter(failure_kind(r["failure"]) for r in rows
                                     if not r["success"])),
            "wall_s": sum(r["wall_s"] for r in rows), "landings": rows}


def run_autopilot(kind: str, runs: int, seed0: int, speedup: float, cells,
                  instance: int = 0, scenario: Path = SCENARIO,
                  camera: str = "model", gust_std: float | None = None,
                  latency_search: float | None = None) -> list[dict]:
    return [run_cell(kind, c, m, runs, seed0, speedup, instance, scenario, camera, gust_std,
                     latency_search) for c, m in cells]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--autopilots", default="ardupilot-sitl,px4-sitl")
    ap.add_argument("--cells", default=",".join(f"{c}:{m}" for c, m in CELLS),
                    help="controller:mode pairs (mode offboard or target)")
    ap.add_argument("--instance", type=int, default=0, choices=range(10),
                    help="the SITLs' instance (their ports): two runs side by side")
    ap.add_argument("--scenario", type=Path, default=SCENARIO,
                    help="the pad: experiments/sitl_standing.toml, or sitl_deck.toml "
                         "(ArduPilot's moving deck, one run at a time on a host)")
    ap.add_argument("--camera", choices=("model", "render"), default="model",
                    help="the fix model, or frames rendered from SITL's truth (--speedup 2 "
                         "at most)")
    ap.add_argument("--wind-gust-std", type=float, default=None,
                    help="the gusts the lander's wind filter expects (m/s; default the "
                         "trial's, 1.0)")
    ap.add_argument("--latency-search", type=float, default=None,
                    help="the most camera latency beyond the stamps' the lander looks for (s; "
                         "0: none; default the trial's, 0.5)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    from mpc_landing.trials.live import TrialSettings
    from mpc_landing.trials.rehearsal import RehearsalError
    from mpc_landing.trials.sitl import RENDER_SPEEDUP, sitl_params
    from mpc_landing.world.scenario import Scenario, ScenarioError

    if a.wind_gust_std is not None:
        try:  # (the trial's own range)
            TrialSettings(wind_gust_std=a.wind_gust_std)
        except ValueError as exc:
            ap.error(f"--wind-gust-std: {exc}")
    if a.latency_search is not None and not 0 <= a.latency_search <= 1.5:
        ap.error(f"--latency-search: must be in [0, 1.5] s, got {a.latency_search}")
    if a.camera == "render" and a.speedup > RENDER_SPEEDUP:
        ap.error(f"--camera render: --speedup {RENDER_SPEEDUP:g} at most (each frame is "
                 f"rendered in the lander's process)")
    cells = []
    for item in a.cells.split(","):
        c, _, m = item.strip().partition(":")
        if m not in ("offboard", "target"):
            ap.error(f"--cells: {item!r} is not CONTROLLER:offboard or CONTROLLER:target")
        cells.append((c, m))
    kinds = [k.strip() for k in a.autopilots.split(",") if k.strip()]
    from mpc_landing.world.sitl import SitlError, sitl_binary

    for k in kinds:
        try:
            sitl_binary(k)
        except SitlError as exc:
            print(f"sitl_landings: {exc}", file=sys.stderr)
            return 2
        try:  # (the scenario and what the autopilot can carry, before any landing)
            sitl_params(k, Scenario.load(a.scenario))
        except (OSError, ScenarioError, RehearsalError) as exc:
            print(f"sitl_landings: {a.scenario}: {exc}", file=sys.stderr)
            return 2
    t0 = time.monotonic()
    with ProcessPoolExecutor(len(kinds)) as pool:
        futures = [pool.submit(run_autopilot, k, a.runs, a.seed, a.speedup, cells, a.instance,
                               a.scenario, a.camera, a.wind_gust_std, a.latency_search)
                   for k in kinds]
        cells = [c for f in futures for c in f.result()]
    print(f"\n{a.runs} landings a cell, seeds {a.seed}-{a.seed + a.runs - 1}, speed-up "
          f"{a.speedup:g}, {a.scenario.name}, camera {a.camera}; {time.monotonic() - t0:.0f} s wall; "
          f"{os.cpu_count()} cores")
    print("| autopilot | lander | success | Wilson 95 % | error median | p95 | time to land "
          "| command period p95 | rose after touchdown | failures |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in cells:
        def mm(v):
            return "-" if v is None else f"{1000 * v:.0f} mm"
        lo, hi = c["wilson95"]
        fails = ", ".join(f"{k} {v}" for k, v in c["failures"].items()) or "-"
        t = "-" if c["time_to_land_median_s"] is None else f"{c['time_to_land_median_s']:.1f} s"
        who = c["controller"] + (" (offboard, identified model)" if c["mode"] == "offboard"
                                 else "")
        per = c["command_period_p95_median_s"]
        per = "-" if per is None else f"{1000 * per:.0f} ms"
        print(f"| {c['autopilot']} | {who} | {c['success']}/{c['runs']} | "
              f"{100 * lo:.0f}-{100 * hi:.0f} % | {mm(c['error_median_m'])} | "
              f"{mm(c['error_p95_m'])} | {t} | {per} | {c['rose_after_touchdown']} | {fails} |")
    if a.json:
        a.json.write_text(json.dumps({"runs": a.runs, "seed": a.seed, "speedup": a.speedup,
                                      "scenario": a.scenario.stem, "cells": cells}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
