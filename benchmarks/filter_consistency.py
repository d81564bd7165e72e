"""Pad-filter consistency in closed-loop landings (issue 12): the normalised estimation error
squared of the relative position, NEES = e' P^-1 e (2 dof), against the truth, in the
tracking phases of SEEDS landings of a scenario (default S1: wind, gusts, +-20 % gain, late
lossy camera, robot odometry).  A consistent filter has E[NEES] = 2; the time-averaged mean of
each landing is compared with the chi^2 95 % band of its effective sample size (one
independent sample per 1 s of tracking, the filter's correlation time), and the share of
landings inside the band is reported.

    .venv/bin/python benchmarks/filter_consistency.py [SCENARIO] [SEEDS]
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.stats import chi2

import mpc_landing.onboard.lander as lander_mod
import mpc_landing.world.world as world_mod
from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.trials.simulated import run_landing
from mpc_landing.world.scenario import Scenario


def nees_of_landing(scenario: Scenario, seed: int) -> np.ndarray:
    worlds, samples = [], []
    orig_init, orig_step = world_mod.SimWorld.__init__, lander_mod.Lander.step

    def init(self, *a, **kw):
        orig_init(self, *a, **kw)
        worlds.append(self)

    def step(self, t, sensors):
        d = orig_step(self, t, sensors)
        est, w = self.estimator, worlds[-1]
        if est.status == "tracking" and not w.on_pad:
            x, (a, b, c) = est.mean, est.position_cov
            s, p = w.state.position, w.pad.position
            e = np.array([x[0] - (p[0] - s[0]), x[1] - (p[1] - s[1])])
            samples.append(float(e @ np.linalg.solve([[a, b], [b, c]], e)))
        return d

    world_mod.SimWorld.__init__, lander_mod.Lander.step = init, step
    try:
        run_landing(scenario, "mpc", seed, mechanics="surrogate")
    finally:
        world_mod.SimWorld.__init__, lander_mod.Lander.step = orig_init, orig_step
    return np.array(samples)


def main(argv: list[str]) -> int:
    ap = Parser(prog="filter_consistency", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=scenario, nargs="?", default="s1_wind")
    ap.add_argument("seeds", type=count(), nargs="?", default=40)
    args = ap.parse_args(argv)
    sc, seeds = args.scenario, args.seeds
    inside, means = 0, []
    for seed in range(seeds):
        n = nees_of_landing(sc, seed)
        if len(n) < 60:
            continue
        m = max(1, int(len(n) * 0.033))  # samples 33 ms apart: one per second
        lo, hi = chi2.ppf([0.025, 0.975], 2 * m) / m
        means.append(float(np.mean(n)))
        inside += lo <= means[-1] <= hi
    print(f"{sc.name}: {len(means)} landings tracked; mean NEES {np.mean(means):.2f} "
          f"(2 if consistent; median {np.median(means):.2f}); inside the chi^2 95 % band: "
          f"{inside}/{len(means)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
