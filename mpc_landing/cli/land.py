"""Simulated landings."""

from __future__ import annotations

from .common import Stages, UsageError, _emit, count, image_out, seed


def cmd_land(args) -> int:
    from ..heliport.client import HeliportClient, HeliportError
    from ..heliport.firmware import FirmwareError, SimulatedHeliport
    from ..heliport.protocol import Status
    from ..heliport.link import SerialHeliport
    from ..trials.simulated import run_landing
    from ..world.scenario import Scenario, ScenarioError

    try:
        scenario = Scenario.load(args.scenario)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    plot = args.plot
    if args.seeds is not None:
        if args.heliport != "model":
            raise UsageError("--seeds: flies with the model heliport only")
        out = _seeds_as_study(scenario, args)
        if out["interrupted"]:
            import signal

            signal.signal(signal.SIGINT, signal.SIG_IGN)  # (a late second Ctrl-C: printing)
        stopped = (f"stopped: {out['flown']} of {args.seeds} landings flown (the ones in "
                   f"flight finished); {args.seeds - out['flown']} not started; the "
                   f"statistics below are of those flown") if out["interrupted"] else None
        if out["flown"] == 0:
            _emit(out, args.json, [stopped])
            return 130
        err_m, err_w = out["touchdown_error_median_m"], out["touchdown_error_worst_m"]
        err_p = out["touchdown_error_p95_m"]
        lo, hi = out["success_wilson95"]
        yaw, tl = out["yaw_offset_p95_deg"], out["time_to_land_median_s"]
        yaw_s = "-" if yaw is None else f"{yaw:.1f} deg"
        time_s = "-" if tl is None else f"{tl:.1f} s (median)"
        _emit(out, args.json, ([stopped] if stopped else []) + [
            f"{scenario.name} / {args.controller}: {out['success']}/{out['flown']} landed and "
            f"verified (Wilson 95 %: {100 * lo:.1f}-{100 * hi:.1f} %); touchdown error "
            f"median {'-' if err_m is None else f'{1000 * err_m:.0f} mm'}, p95 "
            f"{'-' if err_p is None else f'{1000 * err_p:.0f} mm'}, worst "
            f"{'-' if err_w is None else f'{1000 * err_w:.0f} mm'}; yaw p95 {yaw_s}; time to "
            f"land {time_s}",
            "failures: " + ("; ".join(f"{n} x {why}" for why, n in out["failures"].items())
                            or "none")])
        return 130 if stopped else 0
    Stages(not args.json)(f"flying {scenario.name} / {args.controller} / seed {args.seed} "
                          f"(camera {args.camera}, heliport {args.heliport})")
    try:
        if args.heliport == "firmware":
            speed = 4.0
            with SimulatedHeliport(speed=speed) as sim:
                with HeliportClient(sim.port, timeout=3.0) as client:
                    client.wait_for(Status.CLOSED, 20.0)  # the power-up sequence
                    result = run_landing(scenario, args.controller, args.seed,
                                         heliport=SerialHeliport(client, speed, sim),
                                         camera=args.camera)
        else:
            result = run_landing(scenario, args.controller, args.seed, camera=args.camera)
    except (FirmwareError, HeliportError) as exc:
        raise UsageError(f"heliport: {exc}") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if plot is not None:
        result.plot(plot)
    summ = result.summary()
    lines = [f"{scenario.name} / {args.controller} / heliport {args.heliport} / seed {args.seed}"]
    lines += [f"  {e['t']:7.2f} s  {e['state']:<9}  {e['reason']}" for e in summ["events"]]
    err, yaw = summ["touchdown_error_m"], summ["yaw_offset_deg"]
    err_s = "-" if err is None else f"{1000 * err:.0f} mm"
    yaw_s = "-" if yaw is None else f"{yaw:.1f} deg"
    fail_s = f", failure: {summ['failure']}" if summ["failure"] else ""
    how = f" ({summ['centering']})" if summ["centering"] else ""
    lines.append(f"success {summ['success']}{how}, centered {summ['centered']}, touchdown error "
                 f"{err_s}, yaw offset {yaw_s}, {summ['duration_s']:.1f} s{fail_s}")
    if plot is not None:
        lines.append(f"figure: {plot}")
    _emit(summ, args.json, lines)
    return 0 if result.success else 1


def _seeds_as_study(scenario, args) -> dict:
    from ..study.seeds import seed_statistics

    try:
        return seed_statistics(scenario, args.controller, args.seeds, args.seed_start,
                               args.camera, args.workers, args.db, progress=not args.json)
    except ValueError as exc:  # (StudyError: a --db of another study or config)
        raise UsageError(str(exc)) from None


def add_parsers(sub) -> None:
    from ..control.registry import CONTROLLERS

    ld = sub.add_parser("land", help="fly one simulated landing")
    ld.add_argument("--controller", default="mpc", choices=tuple(CONTROLLERS),
                    help="; ".join(f"{k}: {v.description}" for k, v in CONTROLLERS.items()))
    ld.add_argument("--scenario", default="moving", help="experiments/NAME.toml or a path")
    ld.add_argument("--seed", type=seed, default=0,
                    help="the landing's seed (noise, wind, the robot's path)")
    ld.add_argument("--camera", choices=("model", "render"), default="model",
                    help="pad fixes from the calibrated fix model, or rendered frames through "
                    "the detector (slower)")
    ld.add_argument("--heliport", choices=("model", "firmware"), default="model",
                    help="the heliport's firmware model in Python, or its C firmware on the "
                    "simulated ATmega8 (simavr) over a serial pty")
    ld.add_argument("--plot", type=image_out, help="write the figure here (.png)")
    ld.add_argument("--seeds", type=count(1, 10**6),
                    help="fly seeds 0..N-1 and print the statistics")
    ld.add_argument("--seed-start", type=seed, default=0, help="the first seed of --seeds")
    ld.add_argument("--workers", type=count(1, 256), default=None,
                    help="processes for --seeds (default: all cores)")
    ld.add_argument("--db", help="keep --seeds' trial ledger here (a one-cell study)")
    ld.add_argument("--json", action="store_true")
    ld.set_defaults(func=cmd_land)

