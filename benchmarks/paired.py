"""Variants of the lander flown side by side on the same seeds (the MPC, camera model): a row
per variant (landed with its Wilson 95 % interval, the touchdown error median / p95), then
each variant against the first on the paired seeds: the seeds lost and gained (McNemar's
exact test) and the p95 ratio with its bootstrap 95 % interval (``s1_budget.p95_ratio``).
``cone_ab.py`` and ``altitude_ab.py`` fly it."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.stats import wilson_interval
from mpc_landing.study.report import mcnemar_exact
from s1_budget import p95_ratio


def outcome(r) -> tuple[bool, float]:
    """A landing's (landed, touchdown error m or NaN), what ``fly`` returns."""
    return r.success, r.touchdown_error_m if r.success else np.nan


def fly_side_by_side(fly, scenario, seeds: range, workers: int, variants: list, label) -> None:
    """``fly((scenario, variant, seed))`` -> (landed, touchdown error m or NaN); ``label``
    names a variant in the rows."""
    print(f"{scenario.name}, MPC, seeds {seeds.start}-{seeds.stop - 1}, camera model")
    ok, err = {}, {}
    with ProcessPoolExecutor(workers) as pool:
        for i, v in enumerate(variants):
            rows = list(pool.map(fly, [(scenario, v, s) for s in seeds], chunksize=4))
            ok[i] = np.array([k for k, _ in rows])
            err[i] = np.array([e for _, e in rows], dtype=float)
            lo, hi = wilson_interval(int(ok[i].sum()), len(seeds))
            landed = err[i][ok[i]] * 1000
            med, p95 = (np.percentile(landed, q) if len(landed) else np.nan for q in (50, 95))
            print(f"{label(v)}: {int(ok[i].sum())}/{len(seeds)} "
                  f"({100 * lo:.1f}-{100 * hi:.1f} %), median / p95 {med:.1f} / {p95:.1f} mm",
                  flush=True)
    for i, v in enumerate(variants[1:], 1):
        lost = int(np.sum(ok[0] & ~ok[i]))
        gained = int(np.sum(ok[i] & ~ok[0]))
        if ok[i].any() and ok[0].any():
            r, lo, hi = p95_ratio(err[i], err[0])
            ratio = f"p95 ratio {r:.3f} (bootstrap 95 % {lo:.3f}-{hi:.3f})"
        else:
            ratio = "no p95 ratio (no landings)"
        print(f"{label(v)} against {label(variants[0])}: {lost} seeds lost, {gained} gained "
              f"(McNemar p = {mcnemar_exact(lost, gained):.2g}), {ratio}")


def main(argv: list[str], prog: str, doc: str, fly, variants, default: str, what: str,
         label) -> int:
    """The command line of an A/B benchmark: SCENARIO SEEDS WORKERS --first-seed
    --variants (parsed by ``variants``; ``what`` says what they are), flown by ``fly``."""
    ap = Parser(prog=prog, description=doc.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=1000)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    ap.add_argument("--variants", type=variants, default=variants(default),
                    help=f"comma-separated {what}; the first is the reference")
    a = ap.parse_args(argv)
    fly_side_by_side(fly, a.scenario, range(a.first_seed, a.first_seed + a.seeds), a.workers,
                     a.variants, label)
    return 0
