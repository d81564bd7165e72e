"""Does the fast camera model stand in for rendered frames through the detector?  The same
seeds of a scenario flown with both (issue 12: S1, 50 seeds), compared by Fisher's exact test
on the success counts and the Mann-Whitney U test on the touchdown errors of the successes
(scipy); agreement = neither rejects at 5 %.

    .venv/bin/python benchmarks/render_vs_model.py [SCENARIO] [SEEDS] [WORKERS]
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.stats import fisher_exact, mannwhitneyu

from mpc_landing.cli.common import Parser, Stages, count, scenario
from mpc_landing.trials.simulated import run_landing
from mpc_landing.stats import wilson_interval


def _one(args):
    sc, camera, seed = args
    r = run_landing(sc, "mpc", seed, camera=camera)
    return camera, r.success, r.touchdown_error_m if r.success else None, r.failure


def main(argv: list[str]) -> int:
    ap = Parser(prog="render_vs_model", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=50)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    args = ap.parse_args(argv)
    sc, seeds, workers = args.scenario, args.seeds, args.workers
    name = sc.name
    jobs = [(sc, cam, s) for cam in ("model", "render") for s in range(seeds)]
    with ProcessPoolExecutor(workers) as pool:  # (a bar with its ETA on a terminal)
        rows = list(Stages().bar(pool.map(_one, jobs), len(jobs), "landings"))
    out = {}
    for cam in ("model", "render"):
        rs = [r for r in rows if r[0] == cam]
        k = sum(r[1] for r in rs)
        errs = np.array([r[2] for r in rs if r[2] is not None])
        lo, hi = wilson_interval(k, seeds)
        out[cam] = (k, errs)
        print(f"{name} {cam:6s}: {k}/{seeds} ({100 * lo:.1f}-{100 * hi:.1f} %), touchdown "
              f"error median {1000 * np.median(errs):.0f} mm, p95 "
              f"{1000 * np.percentile(errs, 95):.0f} mm" if len(errs) else f"{cam}: {k}/{seeds}")
    (km, em), (kr, er) = out["model"], out["render"]
    p_succ = fisher_exact([[km, seeds - km], [kr, seeds - kr]]).pvalue
    p_err = mannwhitneyu(em, er).pvalue if len(em) and len(er) else float("nan")
    print(f"Fisher exact (success): p = {p_succ:.3f}; Mann-Whitney U (errors): p = {p_err:.3f}; "
          f"{'agree' if min(p_succ, p_err) > 0.05 else 'DIFFER'} at 5 %")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
