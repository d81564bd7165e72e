"""How the lander copes with camera latency it was not told of.

    .venv/bin/python benchmarks/latency_mismatch.py [SCENARIO] [SEEDS] [WORKERS]
        [--errors 0,0.1,0.2,0.3,0.4] [--controller mpc] [--search [--no-spread]]
        [--first-seed N]

A live link stamps a frame with its arrival less a configured latency; a video pipeline's
encoding and decoding, or a loaded machine, make the real latency longer.  Here each fix of
the simulated camera arrives ERROR s later than the scenario's latency and keeps the stamp the
link would give it (ERROR s after its frame was taken), so the lander casts it with the
attitude, height and position of a later instant.  The simulation's own stamps are exact: this
is the only place the mismatch is flown.

``--search``: the lander chooses the extra latency among 0, 0.05, .., 0.5 s from the fixes
(``LanderSettings.latency_search``, as a live trial does; ``mpc_landing/onboard/latency.py``).
``--no-spread``: the fixes are not widened by the candidates' spread while the search is
unsettled (``LatencySearch.spread``; the twenty-third session's ablation).

Per error: success with its Wilson 95 % interval, the touchdown error's median and p95, and the
states the failures ended in.
"""

from __future__ import annotations

import argparse
import functools
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import mpc_landing.trials.simulated as loop
from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.control import registry
from mpc_landing.onboard.latency import LatencySearch, default_extras
from mpc_landing.stats import wilson_interval
from mpc_landing.world.camera import SimCamera


class _LateCamera(SimCamera):
    """Every fix ``error`` s later than modelled, stamped as a link would stamp it."""

    error = 0.0

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        fix, late = self.source.fix, self.error

        def late_fix(*args):
            out = fix(*args)
            if out is None or late == 0.0:
                return out
            arrival, f = out
            return arrival + late, f._replace(t=f.t + late)

        self.source.fix = late_fix


_SETTINGS = loop.LanderSettings
_SPREAD = LatencySearch.spread


def _fly(job):
    sc, seed, controller, error, search, *spread = job
    _LateCamera.error = error
    loop.SimCamera = _LateCamera
    loop.LanderSettings = functools.partial(_SETTINGS, latency_search=default_extras()) \
        if search else _SETTINGS
    if spread and not spread[0]:
        LatencySearch.spread = lambda self, points: None
    try:
        r = loop.run_landing(sc, controller, seed)
    finally:  # (a caller in this process, e.g. a test, flies the plain world after)
        loop.SimCamera, loop.LanderSettings = SimCamera, _SETTINGS
        LatencySearch.spread = _SPREAD
    last = None if r.success else \
        next((st for _, st, _ in reversed(r.states) if st != "failed"), "-")
    return r.success, r.touchdown_error_m, last


def errors(text: str) -> list[float]:
    """``--errors``: comma-separated latencies (s), each in [0, 1]."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None
    bad = [v for v in vals if not 0.0 <= v <= 1.0]
    if bad:
        raise argparse.ArgumentTypeError(f"errors must be in [0, 1] s, got {bad}")
    return vals


def main() -> None:
    ap = Parser(prog="latency_mismatch", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s0_calm")
    ap.add_argument("seeds", type=count(), nargs="?", default=60)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--errors", type=errors, default=[0.0, 0.1, 0.2, 0.3, 0.4])
    ap.add_argument("--controller", choices=sorted(registry.CONTROLLERS), default="mpc")
    ap.add_argument("--search", action="store_true",
                    help="the lander searches the extra latency (0 .. 0.5 s)")
    ap.add_argument("--no-spread", action="store_true",
                    help="with --search: no fix widened by the candidates' spread")
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    args = ap.parse_args()
    if args.no_spread and not args.search:
        ap.error("argument --no-spread: only with --search")
    sc = args.scenario
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    how = ("the latency searched" + (", no spread" if args.no_spread else "")) \
        if args.search else "the latency taken as exact"
    print(f"{sc.name}, {args.controller}, seeds {seeds.start}-{seeds.stop - 1}, the scenario's "
          f"camera latency {sc.camera_latency:g} s, {how}")
    print(f"{'unmodelled':>10s} {'success (Wilson 95 %)':>26s} {'median / p95':>15s}  "
          f"failures ended in")
    with ProcessPoolExecutor(args.workers) as pool:
        for e in args.errors:
            rows = list(pool.map(_fly, [(sc, s, args.controller, e, args.search,
                                         not args.no_spread) for s in seeds],
                                 chunksize=2))
            ok = [err for success, err, _ in rows if success]
            lo, hi = wilson_interval(len(ok), args.seeds)
            p95 = f"{1000 * np.median(ok):5.0f} / {1000 * np.percentile(ok, 95):4.0f} mm" \
                if ok else "    - /    - mm"
            where = Counter(st for success, _, st in rows if not success)
            print(f"{e:8.2f} s {len(ok):>6d}/{args.seeds} ({100 * lo:5.1f}-{100 * hi:5.1f} %) "
                  f"{p95}  {', '.join(f'{k} {n}' for k, n in where.most_common()) or '-'}",
                  flush=True)


if __name__ == "__main__":
    main()
