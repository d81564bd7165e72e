"""FINAL's descent cone side by side on the same seeds: its radius at the pad and its floor
(``SequencerSettings.final_cone_radius`` / ``final_cone_floor``), the MPC, camera model.

    .venv/bin/python benchmarks/cone_ab.py [SCENARIO] [SEEDS] [WORKERS] [--first-seed N]
        [--variants 0:0.05,0.03:0.05]

Each variant is RADIUS:FLOOR (m).  Per variant: landed (Wilson 95 %), the touchdown error
median / p95; then each variant against the first on the paired seeds: the seeds lost and
gained (McNemar's exact test) and the p95 ratio with its bootstrap 95 % interval
(``s1_budget.p95_ratio``).  The twenty-second session's radius 0 against the 0.03 before:
``cone_ab.py s1_wind 2000 2 --first-seed 1000 --variants 0:0.05,0.03:0.05``.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.onboard.states import SequencerSettings
from mpc_landing.stats import wilson_interval
from mpc_landing.study.report import mcnemar_exact
from mpc_landing.trials.simulated import run_landing
from s1_budget import p95_ratio


def variants(text: str) -> list[tuple[float, float]]:
    """``--variants``: comma-separated RADIUS:FLOOR pairs, each a valid sequencer setting."""
    out = []
    for item in text.split(","):
        try:
            radius, floor = (float(v) for v in item.split(":"))
            SequencerSettings(final_cone_radius=radius, final_cone_floor=floor)
        except ValueError as exc:
            why = str(exc) if ":" in item else "expected RADIUS:FLOOR"
            raise argparse.ArgumentTypeError(f"{item!r}: {why}") from None
        out.append((radius, floor))
    return out


def _fly(job):
    sc, (radius, floor), seed = job
    r = run_landing(sc, "mpc", seed, sequencer=SequencerSettings(final_cone_radius=radius,
                                                                  final_cone_floor=floor))
    return r.success, r.touchdown_error_m if r.success else np.nan


def main(argv: list[str]) -> int:
    ap = Parser(prog="cone_ab", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=1000)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    ap.add_argument("--variants", type=variants, default=variants("0:0.05,0.03:0.05"),
                    help="comma-separated RADIUS:FLOOR pairs (m); the first is the reference")
    a = ap.parse_args(argv)
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    print(f"{a.scenario.name}, MPC, seeds {seeds.start}-{seeds.stop - 1}, camera model")
    ok, err = {}, {}
    with ProcessPoolExecutor(a.workers) as pool:
        for v in a.variants:
            rows = list(pool.map(_fly, [(a.scenario, v, s) for s in seeds], chunksize=4))
            ok[v] = np.array([k for k, _ in rows])
            err[v] = np.array([e for _, e in rows], dtype=float)
            lo, hi = wilson_interval(int(ok[v].sum()), a.seeds)
            landed = err[v][ok[v]] * 1000
            med, p95 = (np.percentile(landed, q) if len(landed) else np.nan for q in (50, 95))
            print(f"radius {v[0]:g} m, floor {v[1]:g} m: {int(ok[v].sum())}/{a.seeds} "
                  f"({100 * lo:.1f}-{100 * hi:.1f} %), median / p95 {med:.1f} / {p95:.1f} mm",
                  flush=True)
    ref = a.variants[0]
    for v in a.variants[1:]:
        lost = int(np.sum(ok[ref] & ~ok[v]))
        gained = int(np.sum(ok[v] & ~ok[ref]))
        if ok[v].any() and ok[ref].any():
            r, lo, hi = p95_ratio(err[v], err[ref])
            ratio = f"p95 ratio {r:.3f} (bootstrap 95 % {lo:.3f}-{hi:.3f})"
        else:
            ratio = "no p95 ratio (no landings)"
        print(f"radius {v[0]:g}, floor {v[1]:g} against radius {ref[0]:g}, floor {ref[1]:g}: "
              f"{lost} seeds lost, {gained} gained (McNemar p = {mcnemar_exact(lost, gained):.2g}),"
              f" {ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
