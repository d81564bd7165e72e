"""The seeds a cell fails on, with their reasons and the sequencer's states, for a closer look.

    .venv/bin/python benchmarks/failing_seeds.py SCENARIO SEEDS [WORKERS] [--controller mpc]

Flies seeds 0..SEEDS-1 of the scenario (camera model) and prints one line per failure: the seed,
the reason, the touchdown error if it touched down, and its state sequence with times.
"""

from concurrent.futures import ProcessPoolExecutor

from mpc_landing.cli.common import Parser, controller, count, scenario
from mpc_landing.trials.simulated import run_landing
from mpc_landing.stats import count_failures


def _fly(job):
    scenario, controller, seed = job
    r = run_landing(scenario, controller, seed)
    return seed, r.success, r.failure, r.touchdown_error_m, [(t, s) for t, s, _ in r.states]


def main() -> None:
    ap = Parser(prog="failing_seeds", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario)
    ap.add_argument("seeds", type=count())
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--controller", type=controller, default="mpc")
    args = ap.parse_args()
    sc = args.scenario
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_fly, [(sc, args.controller, s) for s in range(args.seeds)],
                             chunksize=8))
    bad = [r for r in rows if not r[1]]
    print(f"{sc.name} / {args.controller}: {len(bad)} of {args.seeds} seeds failed")
    for seed, _, why, err, states in bad:
        td = f", touchdown error {1000 * err:.0f} mm" if err is not None else ""
        path = " > ".join(f"{s} {t:.1f}" for t, s in states)
        print(f"seed {seed}: {why}{td}\n    {path}")
    print("by kind:", count_failures([r[2] for r in bad]))


if __name__ == "__main__":
    main()
