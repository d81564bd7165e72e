"""S1's error budget: which error source costs the landings and the touchdown precision.

    .venv/bin/python benchmarks/s1_budget.py [SEEDS] [WORKERS] [--scenario s1_wind]
        [--rungs 1,11] [--first-seed 1000] [--against 20]

Flies the MPC on the scenario (default S1, ``experiments/s1_wind.toml``) once as it is, then
without the accelerometer and with it worse or miscalibrated, then with one error source
removed at a time, then with all the sensing errors removed, then with the lander's wind
estimate replaced by the plant's true air velocity (also with the MPC's position weight
raised), then with the tilt limit raised from 12 to 20 deg, then at 12 deg with all of
that ideal and the MPC's weights more aggressive (q_pos x16, r_tilt / 10), and last with a
better accelerometer (its noise / 2 and / 10, the wind filter told), and last the oracle's
sensing with the lander's own wind filter (it and the MPC told the plant's gain): what the air's
estimate alone costs; and the lander told the gain.  The "oracle" rungs
are a diagnostic only a simulation can run (the lander then reads the truth, which a real drone
cannot); they bound what a better wind estimator could buy.  The oracle reads the air as it was
when the navdata in hand was measured: the freshest a sensor on the drone could report.  The
rungs "oracle wind now" read it as it is, ahead of every sensor by the navdata's delay (one
33 ms step, in which a 1 m/s, 2 s gust moves 0.18 m/s, 1-sigma); that was the oracle before
the twentieth session.

Per rung: success with its Wilson 95 % interval, the touchdown error median / p95 of the
landings, and where the p95 comes from -- the estimate's error at touchdown (|estimated -
true drone - pad|), the true horizontal error on entering FINAL (the camera's last view), and
the error the lander itself believed at touchdown (|estimated drone - pad|: near the true
one, the drone touched down knowing it was off, a limit of the control and not of the
estimate).
"""

import argparse
import dataclasses
from collections import deque
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import mpc_landing.trials.simulated as loop
from mpc_landing.cli.common import Parser, count, scenario
from mpc_landing.control import registry
from mpc_landing.control.mpc import LandingMPC
from mpc_landing.onboard.lander import Lander
from mpc_landing.onboard.wind import WindEstimator
from mpc_landing.world.world import SimWorld
from mpc_landing.stats import wilson_interval

IDEAL_CAMERA = dict(camera_latency=0.0, camera_jitter=0.0, camera_dropout=0.0,
                    camera_outliers=0.0, frame_rate=30.0)
EXACT_GAIN = dict(gain_mismatch=0.0)
CLEAN_NAVDATA = dict(attitude_noise=0.0, velocity_noise=0.0, altitude_noise=0.0,
                     yaw_rate_noise=0.0)
IDEAL = {**IDEAL_CAMERA, **EXACT_GAIN, **CLEAN_NAVDATA}
TILT20 = dict(tilt_max=0.35)  # rad: control:euler_angle_max raised from 0.21
# (label, scenario changes, oracle wind (True: as sensed, "now": as it is, "gain": the
# lander's own wind filter, it and the MPC told the plant's gain), MPC settings changed[, the
# lander's wind filter settings changed])
RUNGS = (("as it is", {}, False, {}),
         ("no accelerometer (the wind from the velocity alone)", dict(accelerometer=False),
          False, {}),
         ("accelerometer noise and bias x2 (0.2, 0.4 m/s^2)",
          dict(accel_noise=0.2, accel_bias=0.4), False, {}),
         ("drag coefficient +-20 % (the estimator's c1 wrong)", dict(drag_mismatch=0.2),
          False, {}),
         ("no gusts (steady wind kept)", dict(gust_std=0.0), False, {}),
         ("ideal camera (no latency, drop-outs, outliers; 30 Hz)", IDEAL_CAMERA, False, {}),
         ("exact plant gain", EXACT_GAIN, False, {}),
         ("noise-free navdata", CLEAN_NAVDATA, False, {}),
         ("all three above", IDEAL, False, {}),
         ("oracle wind", {}, True, {}),
         ("oracle wind, all three above", IDEAL, True, {}),
         ("oracle wind, all three, MPC q_pos x4 (64)", IDEAL, True, dict(q_pos=64.0)),
         ("tilt limit 20 deg (s1_wind_tilt20)", TILT20, False, {}),
         ("tilt limit 20 deg, oracle wind, all three, q_pos x4", {**TILT20, **IDEAL}, True,
          dict(q_pos=64.0)),
         ("oracle wind, all three, q_pos x16 (256)", IDEAL, True, dict(q_pos=256.0)),
         ("oracle wind, all three, r_tilt / 10 (1)", IDEAL, True, dict(r_tilt=1.0)),
         ("oracle wind now (ahead of the navdata by its delay)", {}, "now", {}),
         ("oracle wind now, all three (the bound before the twentieth session)", IDEAL,
          "now", {}),
         ("oracle wind, exact plant gain", EXACT_GAIN, True, {}),
         ("the oracle of the same plant: ideal camera and navdata, the true wind and gain",
          {**IDEAL_CAMERA, **CLEAN_NAVDATA}, True, {}),
         ("the same, the wind now", {**IDEAL_CAMERA, **CLEAN_NAVDATA}, "now", {}),
         ("accelerometer noise / 2 (0.05 m/s^2), the wind filter told", dict(accel_noise=0.05),
          False, {}, dict(accel_std=0.05)),
         ("accelerometer noise / 10 (0.01 m/s^2), the wind filter told",
          dict(accel_noise=0.01), False, {}, dict(accel_std=0.01)),
         ("the oracle's sensing, the wind estimated (filter and MPC told the gain)",
          {**IDEAL_CAMERA, **CLEAN_NAVDATA}, "gain", {}),
         ("the filter and MPC told the gain (the camera and navdata as they are)", {}, "gain",
          {}))


_MPC = registry.CONTROLLERS["mpc"]


class _RecordedWorld(SimWorld):
    last = None

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        _RecordedWorld.last = self


def _plant_gain() -> float:
    """The plant's own tilt coupling now (its draw and its battery)."""
    plant = _RecordedWorld.last.plant
    return plant.config.gain_mismatch * plant.battery_gain()


class _TrueAir:
    """The plant's true air velocity in place of the lander's estimate (the oracle): as it
    was when the navdata in hand was measured (the measurement delay; a perfect sensor on the
    drone reports no later air), or, with ``now``, as it is (a look-ahead no sensor has)."""

    now = False  # (set in the worker, before the lander is built)

    def __init__(self):
        self._seen = None

    def update(self, nav) -> None:
        plant = _RecordedWorld.last.plant
        if self._seen is None:
            lag = 0 if self.now else plant.config.measurement_delay_steps
            self._seen = deque([plant.wind] * (lag + 1), maxlen=lag + 1)
        self._seen.append(plant.wind)

    @property
    def wind(self):
        return self._seen[0]

    @property
    def gain(self) -> float:
        return _plant_gain()


class _TunedLander(Lander):
    """The lander with its wind filter's settings changed by :attr:`wind_changes` (set
    in the worker)."""

    wind_changes: dict = {}

    def __init__(self, settings):
        super().__init__(dataclasses.replace(
            settings, wind=dataclasses.replace(settings.wind, **self.wind_changes)))


class _GainToldWind(WindEstimator):
    """The lander's wind filter with the plant's tilt coupling (its draw and its battery) in
    its model, and handing it to the MPC: what is left of the oracle's knowledge is the air."""

    def __init__(self, *a):
        super().__init__(*a)
        self._f10_model = self._f10

    def update(self, nav) -> None:
        k = self.gain
        self._f10 = (self._f10_model[0] * k, self._f10_model[1] * k)
        super().update(nav)

    @property
    def gain(self) -> float:
        return _plant_gain()


class _GainToldLander(Lander):
    def __init__(self, settings):
        super().__init__(settings)
        self.wind = _GainToldWind(self.wind.settings, settings.model.p, self.wind.Ts)


class _OracleLander(Lander):
    def __init__(self, settings):
        super().__init__(settings)
        self.wind = _TrueAir()


def _fly(job):
    scenario, seed, oracle, mpc, *wind = job
    loop.SimWorld = _RecordedWorld
    _TunedLander.wind_changes = wind[0] if wind else {}
    loop.Lander = _GainToldLander if oracle == "gain" else _OracleLander if oracle \
        else _TunedLander
    _TrueAir.now = oracle == "now"
    registry.CONTROLLERS["mpc"] = dataclasses.replace(
        _MPC, landing=lambda tilt, delay, model: LandingMPC(
            dataclasses.replace(registry._mpc_settings(tilt, delay, model), **mpc)))
    r = loop.run_landing(scenario, "mpc", seed)
    if not r.success:
        return False, None, None, None, None
    true_rel = r.drone[:, :2] - r.pad[:, :2]
    k_td = int(np.argmin(np.abs(r.height)))  # the step on the pad's top
    final = [t for t, state, _ in r.states if state == "final"]
    k_fin = int(np.searchsorted(r.t, final[0])) if final else k_td
    return (True, r.touchdown_error_m, float(np.linalg.norm(r.rel_est[k_td] - true_rel[k_td])),
            float(np.linalg.norm(true_rel[k_fin])), float(np.linalg.norm(r.rel_est[k_td])))


def rung_numbers(text: str) -> list[int]:
    """``--rungs``: comma-separated rung numbers, 1 .. len(RUNGS)."""
    try:
        chosen = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") \
            from None
    bad = [i for i in chosen if not 1 <= i <= len(RUNGS)]
    if bad:
        raise argparse.ArgumentTypeError(f"rungs are 1 .. {len(RUNGS)}, got {bad}")
    return chosen


def main() -> None:
    ap = Parser(prog="s1_budget", description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=count(), nargs="?", default=200)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("--scenario", type=scenario, default="s1_wind")
    ap.add_argument("--rungs", type=rung_numbers, default=None,
                    help="comma-separated rung numbers (1-based) to fly; default all")
    ap.add_argument("--first-seed", type=count(0), default=0,
                    help="the seeds are FIRST .. FIRST + SEEDS - 1 (default 0)")
    ap.add_argument("--against", type=rung_numbers, default=None, metavar="N",
                    help="also print each rung's p95 over rung N's (flown too), with a "
                         "bootstrap 95 %% interval over the seeds")
    args = ap.parse_args()
    chosen = list(range(1, len(RUNGS) + 1) if args.rungs is None else args.rungs)
    if args.against is not None:
        if len(args.against) != 1:
            ap.error(f"argument --against: one rung, got {len(args.against)}")
        chosen = [i for i in chosen if i != args.against[0]] + args.against
    errors = {}
    base = args.scenario
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"{base.name}, MPC, {args.seeds} seeds a rung ({seeds.start}-{seeds.stop - 1}, "
          f"camera model)")
    print(f"{'rung':55s} {'success (Wilson 95 %)':>26s} {'error median / p95':>19s}"
          f" {'estimate error p95':>19s} {'|rel| at FINAL p95':>19s}"
          f" {'believed at touchdown p95':>26s}")
    with ProcessPoolExecutor(args.workers) as pool:
        for i in chosen:
            label, changes, oracle, mpc, *wind = RUNGS[i - 1]
            sc = dataclasses.replace(base, **changes)
            rows = list(pool.map(_fly, [(sc, s, oracle, mpc, *wind) for s in seeds],
                                 chunksize=4))
            ok = [r for r in rows if r[0]]
            errors[i] = np.array([r[1] if r[0] else np.nan for r in rows])
            lo, hi = wilson_interval(len(ok), args.seeds)
            err, est, fin, own = (np.array([r[i] for r in ok]) * 1000 for i in (1, 2, 3, 4))
            pc = (lambda a, q: float(np.percentile(a, q)) if len(a) else float("nan"))
            print(f"{i}. {label:52s} {len(ok):>5d}/{args.seeds} ({100 * lo:5.1f}-{100 * hi:5.1f} %)"
                  f" {pc(err, 50):8.0f} / {pc(err, 95):4.0f} mm {pc(est, 95):16.0f} mm"
                  f" {pc(fin, 95):16.0f} mm {pc(own, 95):23.0f} mm", flush=True)

    if args.against is not None:
        ref = args.against[0]
        for i in chosen[:-1]:
            r, lo, hi = p95_ratio(errors[i], errors[ref])
            print(f"p95 of rung {i} over rung {ref}: {r:.3f} (bootstrap 95 % {lo:.3f}-{hi:.3f})")


def p95_ratio(a: np.ndarray, b: np.ndarray, resamples: int = 2000, seed: int = 0):
    """p95(a) / p95(b) over the landings of each (NaN: a failure, left out), and its 95 %
    percentile-bootstrap interval, the seeds resampled together (the rungs fly the same
    seeds)."""
    rng = np.random.default_rng(seed)
    ratio = lambda x, y: np.nanpercentile(x, 95) / np.nanpercentile(y, 95)  # noqa: E731
    idx = rng.integers(0, len(a), size=(resamples, len(a)))
    boot = [ratio(a[k], b[k]) for k in idx]
    return float(ratio(a, b)), *(float(v) for v in np.percentile(boot, [2.5, 97.5]))


if __name__ == "__main__":
    main()
