"""Issue 34's sequencer changes side by side on the same seeds: before (ACQUIRE timed from its
start, the search spiral's delay from ACQUIRE's start), the ACQUIRE fix alone, both (each with
3 retries, as then), both with 4 retries, and today's settings (also the descent's hysteresis).

    .venv/bin/python benchmarks/sequencer_ab.py [SCENARIO] [SEEDS] [WORKERS]

Per variant: landed (Wilson 95 %) and the failing seeds; then McNemar's exact test of
"both" against "before" on the paired seeds.
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.onboard.states import SequencerSettings
from mpc_landing.stats import wilson_interval
from mpc_landing.study.report import mcnemar_exact
from mpc_landing.trials.simulated import run_landing

_NO_HYSTERESIS = SequencerSettings().go_margin  # (go_hold_margin = go_margin: none)
VARIANTS = {"before": SequencerSettings(acquire_progress=1e9, search_near=1e9, max_retries=3,
                                        go_hold_margin=_NO_HYSTERESIS),
            "acquire fix": SequencerSettings(search_near=1e9, max_retries=3,
                                             go_hold_margin=_NO_HYSTERESIS),
            "both": SequencerSettings(max_retries=3, go_hold_margin=_NO_HYSTERESIS),
            "4 retries": SequencerSettings(go_hold_margin=_NO_HYSTERESIS),
            "hysteresis": SequencerSettings()}


def _fly(job):
    sc, variant, seed = job
    r = run_landing(sc, "mpc", seed, sequencer=VARIANTS[variant])
    return variant, seed, r.success, r.failure


def main(argv: list[str]) -> int:
    ap = Parser(prog="sequencer_ab", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=1000)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    a = ap.parse_args(argv)
    jobs = [(a.scenario, v, s) for v in VARIANTS for s in range(a.seeds)]
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(_fly, jobs, chunksize=8))
    ok = {v: {s: k for vv, s, k, _ in rows if vv == v} for v in VARIANTS}
    for v in VARIANTS:
        n = sum(ok[v].values())
        lo, hi = wilson_interval(n, a.seeds)
        bad = [(s, why) for vv, s, k, why in rows if vv == v and not k]
        print(f"{v:12s} {n}/{a.seeds} ({100 * lo:.1f}-{100 * hi:.1f} %)  failed: {bad}")
    for new, old in (("both", "before"), ("4 retries", "both"), ("hysteresis", "4 retries")):
        b = sum(ok[old][s] and not ok[new][s] for s in range(a.seeds))
        c = sum(ok[new][s] and not ok[old][s] for s in range(a.seeds))
        print(f"{new} vs {old}: {b} seeds lost, {c} gained, McNemar p = {mcnemar_exact(b, c):.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
