"""``bench loop`` of two or more source trees in one process, interleaved run by run.

    .venv/bin/python benchmarks/loop_ab.py OLD_TREE NEW_TREE [MORE_TREES ...] [--rounds 10]
    e.g.  git worktree add /tmp/base 1ec3dd5 && .venv/bin/python benchmarks/loop_ab.py /tmp/base .

Each tree's ``mpc_landing`` is copied (with its ``experiments/``) under a private name into a
temporary directory and imported side by side, so both fly in the same interpreter, alternating
landing by landing: slow phases of a shared machine hit both alike, which separate processes
(``loop_compare.sh``) do not guarantee.  Prints per controller the best and the lower-quartile
microseconds per plant step of each tree, its ratio to the first tree's, and the real-time
factors, with the workload beside: the steps flown and the camera fixes fused (each costs
about 25 us, half a step); with ``--calls``, the function calls a step (Python and C).  The
trees fly the same seeded scenario but not always the same landing (a controller that loses
the pad fuses fewer fixes and searches instead): compare the ratios where the workloads
agree.
"""

import importlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

from mpc_landing.cli.common import Parser, controller, count, number, seed


def load(tree: Path, name: str, into: Path):
    root = into / name
    shutil.copytree(tree / "mpc_landing", root / name,
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(tree / "experiments", root / "experiments")
    sys.path.insert(0, str(root))
    bench = importlib.import_module(f"{name}.bench")
    try:  # (the layout of issue 29; trees before it kept run_landing in loop.py)
        simulated = importlib.import_module(f"{name}.trials.simulated")
    except ModuleNotFoundError:
        simulated = importlib.import_module(f"{name}.loop")
    return bench.loop_bench_setup, simulated.run_landing, name


def controllers(text: str) -> list[str]:
    """``--controllers``: comma-separated registered controller names."""
    return [controller(name) for name in text.split(",")]


def counted_fixes(package: str, fly) -> int:
    """The camera fixes the pad filter is given during ``fly()`` (the filter's module moved
    into ``onboard/`` with issue 11)."""
    for mod in ("onboard.estimation", "estimation"):
        try:
            cls = importlib.import_module(f"{package}.{mod}").PadEstimator
            break
        except ImportError:
            continue
    orig, n = cls.update_camera, [0]

    def counting(self, m):
        n[0] += 1
        return orig(self, m)

    cls.update_camera = counting
    try:
        fly()
    finally:
        cls.update_camera = orig
    return n[0]


def calls_per_step(fly) -> tuple[float, float]:
    """The Python-level and the C-level function calls per step of the landing ``fly()``
    returns (counted with ``sys.setprofile``, one run): the interpreter's overhead, which the
    timings cannot split out."""
    n = [0, 0]

    def count(frame, event, arg):
        if event == "call":
            n[0] += 1
        elif event == "c_call":
            n[1] += 1

    sys.setprofile(count)
    try:
        res = fly()
    finally:
        sys.setprofile(None)
    return n[0] / len(res.t), n[1] / len(res.t)


def main() -> None:
    ap = Parser(prog="loop_ab", description=__doc__.splitlines()[0])
    ap.add_argument("trees", type=Path, nargs="+", metavar="TREE")
    ap.add_argument("--rounds", type=count(1, 10**4), default=10)
    ap.add_argument("--seconds", type=number(0.0, 3600.0, "s"), default=60.0)
    ap.add_argument("--controllers", type=controllers, default="lqr-k3,mpc")
    ap.add_argument("--seed", type=seed, default=0, help="the landing's seed (bench loop: 0)")
    ap.add_argument("--calls", action="store_true",
                    help="also count the function calls per step (one more run a tree)")
    args = ap.parse_args()
    if len(args.trees) < 2:
        sys.exit("loop_ab: give at least two trees")
    for tree in args.trees:
        if not (tree / "mpc_landing").is_dir():
            sys.exit(f"loop_ab: {tree} holds no mpc_landing package")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {str(tree): load(tree.resolve(), f"tree_{i}", Path(tmp))
                 for i, tree in enumerate(args.trees)}
        us: dict = {}
        fixes: dict = {}
        calls: dict = {}
        for r in range(args.rounds):
            for ctl in args.controllers:
                for label, (setup, run, package) in trees.items():
                    sc, hold = setup(args.seconds)
                    if r == 0:  # warm up (imports, CasADi's problem, caches), counting fixes
                        fixes[(ctl, label)] = counted_fixes(package, lambda: run(
                            sc, ctl, args.seed, mechanics="surrogate", sequencer=hold))
                        if args.calls:
                            calls[(ctl, label)] = calls_per_step(lambda: run(
                                sc, ctl, args.seed, mechanics="surrogate", sequencer=hold))
                    t0 = time.perf_counter()
                    res = run(sc, ctl, args.seed, mechanics="surrogate", sequencer=hold)
                    wall = time.perf_counter() - t0
                    us.setdefault((ctl, label), []).append(
                        (1e6 * wall / len(res.t), res.duration_s / wall, len(res.t)))
    for ctl in args.controllers:
        first = None
        for label in trees:
            runs = sorted(us[(ctl, label)])
            first = first or runs[0][0]
            steps, nf = runs[0][2], fixes[(ctl, label)]
            print(f"{ctl:7s} {label}: best {runs[0][0]:6.1f} us/step ({runs[0][1]:5.0f}x real "
                  f"time), q25 {runs[len(runs) // 4][0]:6.1f}, time per step / first's "
                  f"{runs[0][0] / first:.3f}; {steps} steps, {nf} fixes "
                  f"({nf / steps:.3f} a step)" + (
                      "; calls a step: {:.1f} Python, {:.1f} C".format(*calls[(ctl, label)])
                      if args.calls else ""))


if __name__ == "__main__":
    main()
