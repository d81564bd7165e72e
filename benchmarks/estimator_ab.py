"""Issue 34's adjustable process-noise level against the fixed level it replaced, on the same
seeds: landed (Wilson 95 %), the touchdown error's median and p95, and McNemar's exact test of
the paired outcomes.

    .venv/bin/python benchmarks/estimator_ab.py [SCENARIO] [SEEDS] [WORKERS] [--latency S]

``--latency`` overrides the scenario's camera latency (s), as the edges' latency curve does.
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

import mpc_landing.onboard.lander as lander_mod
from mpc_landing.cli.common import Parser, count, number, scenario
from mpc_landing.onboard.estimation import EstimatorSettings, PadEstimator
from mpc_landing.stats import wilson_interval
from mpc_landing.study.report import mcnemar_exact
from mpc_landing.trials.simulated import run_landing

VARIANTS = ("fixed level (before)", "adjustable level (now)")


def _fixed_level(settings: EstimatorSettings = EstimatorSettings()) -> PadEstimator:
    return PadEstimator(replace(settings, pad_accel_std_min=settings.pad_accel_std))


def _fly(job):
    sc, variant, seed = job
    lander_mod.PadEstimator = _fixed_level if variant == 0 else PadEstimator
    r = run_landing(sc, "mpc", seed)
    return variant, seed, r.success, r.touchdown_error_m


def main(argv: list[str]) -> int:
    ap = Parser(prog="estimator_ab", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=200)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--latency", type=number(0.0, 1.4, "s", low_open=False), default=None)
    args = ap.parse_args(argv)
    sc = args.scenario if args.latency is None else replace(args.scenario,
                                                            camera_latency=args.latency)
    jobs = [(sc, v, s) for s in range(args.seeds) for v in (0, 1)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_fly, jobs, chunksize=8))
    ok = {v: {s: good for vv, s, good, _ in rows if vv == v} for v in (0, 1)}
    print(f"{sc.name} (camera latency {sc.camera_latency} s), mpc, seeds 0-{args.seeds - 1}")
    for v, name in enumerate(VARIANTS):
        n = sum(ok[v].values())
        lo, hi = wilson_interval(n, args.seeds)
        err = np.array([e for vv, _, good, e in rows if vv == v and good and e is not None])
        tail = (f"median {1000 * np.median(err):.1f} mm, p95 {1000 * np.percentile(err, 95):.1f}"
                f" mm" if len(err) else "no touchdown")
        print(f"  {name:<24} {n}/{args.seeds} ({100 * lo:.1f}-{100 * hi:.1f} %)  {tail}")
    lost = sum(ok[0][s] and not ok[1][s] for s in ok[0])
    gained = sum(ok[1][s] and not ok[0][s] for s in ok[0])
    print(f"  paired: {lost} lost, {gained} gained, McNemar p = "
          f"{mcnemar_exact(lost, gained):.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
