"""Where the closed loop's time goes: microseconds per plant step of each component, for the
``bench loop`` landing (driving robot, held in APPROACH, model camera, in-process heliport).

    .venv/bin/python benchmarks/loop_profile.py [--controller mpc|lqr-k3] [--seconds 60]

Each component's public entry point is wrapped with a timer for one run (the wrappers cost
about 0.3 us a call); "loop body" is the rest: the glue in the loop, the lander and the world.
"""

import time
from collections import Counter

import mpc_landing.onboard.lander as lander
from mpc_landing.bench import loop_bench_setup
from mpc_landing.cli.common import Parser, number
from mpc_landing.control.axes import AxisPair
from mpc_landing.control.mpc import LandingMPC
from mpc_landing.heliport.link import ModelHeliport
from mpc_landing.trials.simulated import run_landing
from mpc_landing.onboard.estimation import PadEstimator
from mpc_landing.onboard.sequencer import Sequencer
from mpc_landing.world.platform import SpeedProfile
from mpc_landing.world.plant import TruthPlant
from mpc_landing.vision.fixmodel import CameraFixModel

SPOTS = [(TruthPlant, "step", "plant"), (PadEstimator, "predict", "filter predict"),
         (PadEstimator, "update_camera", "filter update (with replay)"),
         (lander, "fix_to_measurement", "fix -> measurement"), (Sequencer, "step", "sequencer"),
         (CameraFixModel, "fix", "camera model"),
         (LandingMPC, "step", "MPC"), (AxisPair, "step", "LQ"),
         (SpeedProfile, "state", "robot"), (ModelHeliport, "advance", "heliport model")]


def main() -> None:
    ap = Parser(prog="loop_profile", description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="mpc", choices=("mpc", "lqr-k3"))
    ap.add_argument("--seconds", type=number(0.0, 3600.0, "s"), default=60.0)
    args = ap.parse_args()
    spent, calls = Counter(), Counter()

    def timed(fn, label):
        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                spent[label] += time.perf_counter() - t0
                calls[label] += 1
        return wrapper

    for owner, name, label in SPOTS:
        setattr(owner, name, timed(getattr(owner, name), label))
    sc, hold = loop_bench_setup(args.seconds)
    run_landing(sc, args.controller, 0, mechanics="surrogate", sequencer=hold)  # warm up
    spent.clear()
    calls.clear()
    t0 = time.perf_counter()
    r = run_landing(sc, args.controller, 0, mechanics="surrogate", sequencer=hold)
    wall = time.perf_counter() - t0
    n = len(r.t)
    print(f"{args.controller}: {n} steps, {1e6 * wall / n:.1f} us per step "
          f"({r.duration_s / wall:.0f}x real time, instrumented)")
    for label, sec in spent.most_common():
        print(f"  {label:<28} {1e6 * sec / n:6.1f} us/step   {calls[label]:5d} calls, "
              f"{1e6 * sec / calls[label]:6.1f} us/call")
    print(f"  {'loop body':<28} {1e6 * (wall - sum(spent.values())) / n:6.1f} us/step")


if __name__ == "__main__":
    main()
