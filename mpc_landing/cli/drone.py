"""Live trials: the AR.Drone emulator, a trial (`fly`), a rehearsal, and a flight log's replay."""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from .common import (Stages, UsageError, _emit, _floats, count, folder_out, image_out,
                     number, readable_file, seed)
from .vehicles import build_emulator, host_port, load_scenario, mavlink_vehicle


def loopback(text: str) -> str:
    """An emulator's address: loopback only (argparse type)."""
    import argparse

    from ..world.emulators.base import EmulatorError, check_loopback

    try:
        return check_loopback(text)
    except EmulatorError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cmd_emulate(args) -> int:
    import signal
    import threading

    import numpy as np

    from ..world.emulators.base import robot_report

    lock = threading.Lock()

    def emit(event: dict) -> None:
        with lock:
            print(json.dumps(event), flush=True)

    sys.setswitchinterval(0.0005)  # (the renderer must not delay the sockets' threads by 5 ms)
    sc, drone, emulator, silent = build_emulator(args, emit)
    rng = np.random.default_rng(args.seed + 7919)  # (the robot's reports)
    pr = drone.world.prior
    emit({"event": "ready", "address": args.address, "scenario": sc.name, "seed": args.seed,
          "vehicle": "ardrone" if args.mavlink is None else args.autopilot,
          "prior": {"rel": list(pr.rel), "velocity": list(pr.velocity), "std": pr.std}})
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())

    def commands():
        for line in sys.stdin:
            word, *rest = line.split() or [""]
            with emulator.lock:
                if word == "quit":
                    break
                if word == "report":
                    r = robot_report(drone.world, rng)
                    emit({"event": "report", "t": round(drone.t, 3), "rel": list(r.rel),
                          "velocity": list(r.velocity), "std": r.std})
                    continue
                if word == "targets" and args.mavlink is not None:
                    tg = drone.targets
                    emit({"event": "targets", "n": len(tg),
                          "errors_m": [float(np.hypot(dx, dy)) for _, dx, dy, _ in tg],
                          "distances_m": [round(d, 3) for *_, d in tg]})
                    continue
                if word in ("unplug", "plug"):
                    emulator.unplugged = word == "unplug"
                elif word in ("silence", "speak"):
                    setattr(emulator, silent, word == "silence")
                elif word == "battery" and rest:
                    try:
                        want = float(rest[0])
                    except ValueError:
                        continue
                    drone.battery_offset = 0.0
                    drone.battery_offset = max(0.0, drone.battery - want)
                else:
                    continue
            emit({"event": "injected", "t": round(drone.t, 3), "fault": line.strip()})
        else:  # (end of file: the console is gone, the emulator serves on)
            return
        stop.set()  # (quit)

    if args.console:
        threading.Thread(target=commands, daemon=True).start()
    while not stop.wait(0.2):
        if emulator.failure is not None:  # (a dead thread: never a process that looks alive)
            emulator.stop()
            emit({"event": "failed", "reason": emulator.failure})
            raise UsageError(f"emulator: {emulator.failure}")
    emulator.stop()
    return 0


def _vehicle_model(args):
    """The ``--model`` file's VehicleModel (validated at the edge), or None."""
    from ..model import ModelFileError, VehicleModel

    if getattr(args, "model", None) is None:
        return None
    try:
        return VehicleModel.load(args.model)
    except ModelFileError as exc:
        raise UsageError(f"--model: {exc}") from None


def _settings(args):
    from ..control.registry import landing_controller
    from ..onboard.latency import default_extras
    from ..trials.live import TrialSettings

    model = _vehicle_model(args)
    try:
        s = TrialSettings(controller=args.controller, max_height=args.max_height,
                          max_distance=args.max_distance, land_battery=args.land_battery,
                          duration=args.duration, command_delay=args.command_delay,
                          mode=args.mode, wind_gust_std=args.wind_gust_std,
                          latency_search=default_extras(largest=args.latency_search)
                          if args.latency_search > 0 else (),
                          **({} if model is None else {"model": model}))
        if model is not None:  # (a controller with no design on this model: say so now)
            landing_controller(s.controller, s.limits.tilt_max, s.command_delay, model)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return s


def _trial_lines(head: str, s: dict) -> list[str]:
    lines = [head]
    lines += [f"  {e['t']:7.2f} s  {e['state']:<9}  {e['reason']}" for e in s["events"]]
    lines += [f"  {e['t']:7.2f} s  STOP {e['kind']}: {e['detail']}" for e in s["stops"]]
    how = f" ({s['centering']})" if s["centering"] else ""
    fail = f", failure: {s['failure']}" if s["failure"] else ""

    def ms(v):
        return "-" if v is None else f"{1000 * v:.1f} ms"

    lines.append(f"success {s['success']}{how}{fail}; {s['duration_s']:.1f} s, drone "
                 f"{s['control_state'].lower()}")
    lines.append(f"frame arrival -> command: median {ms(s['latency_median_s'])}, p99 "
                 f"{ms(s['latency_p99_s'])} ({s['latencies']} fixes); command period median "
                 f"{ms(s['command_period_median_s'])}, p1 {ms(s['command_period_p1_s'])}, p99 "
                 f"{ms(s['command_period_p99_s'])}; navdata {s['navdata_rate_hz']:.1f} Hz")
    return lines


def cmd_fly(args) -> int:
    from ..trials.flightlog import FlightLog, FlightLogError
    from ..heliport.client import HeliportClient, HeliportError
    from ..heliport.link import SerialHeliport
    from ..trials.live import TrialError, run_trial
    from ..links.ardrone import ARDroneClient, ARDroneError
    from ..protocols.mavlink import MavlinkError
    from ..links.robot import RobotLink

    s = _settings(args)
    if args.mode == "target" and args.mavlink is None:
        raise UsageError("--mode target: the autopilot lands, so it needs --mavlink")
    robot_at = host_port(args.robot, "--robot") if args.robot is not None else None
    prior = None
    if args.prior is not None:
        v = _floats(args.prior, "--prior")
        if len(v) not in (2, 4):
            raise UsageError(f"--prior: X,Y or X,Y,VX,VY (m, m/s), got {args.prior!r}")
        prior = ((v[0], v[1]), (v[2], v[3]) if len(v) == 4 else (0.0, 0.0), 0.5)
    where = args.mavlink or args.drone
    drone = mavlink_vehicle(args) if args.mavlink is not None else \
        ARDroneClient(args.drone, video_latency=args.video_latency)
    log = robot = None
    try:
        with HeliportClient(args.heliport, timeout=3.0) as hc:
            try:
                drone.connect()
                if robot_at is not None:
                    robot = RobotLink(*robot_at, drone.now).start()
                if args.log is not None:
                    args.log.mkdir(parents=True, exist_ok=True)
                    log = FlightLog(args.log / f"trial-{time.strftime('%Y%m%d-%H%M%S')}.sqlite")
                    log.put("trial", {"kind": "live", "drone": where, "mode": args.mode,
                                      "heliport": args.heliport})
                result = run_trial(drone, SerialHeliport(hc, 1.0), s, prior=prior, log=log,
                                   robot=robot)
            finally:
                if robot is not None:
                    robot.close()
    except (FlightLogError, HeliportError, ARDroneError, MavlinkError, TrialError,
            OSError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        drone.close()
        if log is not None:
            log.close()
    summ = result.summary()
    if log is not None:
        summ["log"] = str(log.path)
    _emit(summ, args.json, _trial_lines(f"trial: {where} / heliport {args.heliport} / "
                                        f"{args.controller if args.mode == 'offboard' else 'target mode'}", summ)
          + ([f"flight log: {log.path}"] if log is not None else []))
    return 0 if result.success else 1


def cmd_rehearse(args) -> int:
    from ..heliport.client import HeliportError
    from ..heliport.firmware import FirmwareError
    from ..stats import wilson_interval
    from ..trials.live import TrialError
    from ..links.ardrone import ARDroneError
    from ..world.emulators.base import EmulatorError
    from ..protocols.mavlink import MavlinkError
    from ..trials.rehearsal import RehearsalError, rehearse

    sc = load_scenario(args.scenario)
    s = _settings(args)
    if args.mode == "target" and args.vehicle == "ardrone":
        raise UsageError("--mode target: the autopilot lands, so it needs --vehicle px4 or "
                         "ardupilot")
    from ..model import AR_DRONE
    from ..trials.identify import IdentifyError
    from ..trials.sitl import SITL_VEHICLES, rehearse_sitl
    from ..world.sitl import SitlError, sitl_binary

    sitl = args.vehicle in SITL_VEHICLES
    if sitl:
        try:
            binary = sitl_binary(args.vehicle, args.sitl)
        except SitlError as exc:
            raise UsageError(str(exc)) from None
    elif args.sitl is not None:
        raise UsageError("--sitl: only with --vehicle ardupilot-sitl or px4-sitl")
    elif args.camera != "model":
        raise UsageError("--camera: only with --vehicle ardupilot-sitl or px4-sitl (the "
                         "emulators stream video their pad camera reads)")
    runs = []
    say = Stages(not args.json, args.runs)
    t0 = time.monotonic()
    for i in range(args.runs):
        sd = args.seed + i
        eta = "" if not i else \
            f"; about {(time.monotonic() - t0) / i * (args.runs - i) / 60:.1f} min to go"
        say(f"rehearsal, seed {sd}: {args.vehicle} / {args.controller} / {args.mode}{eta}")
        try:
            if sitl:
                r = rehearse_sitl(args.vehicle, args.scenario, sd, args.controller, args.mode,
                                  binary, args.speedup, args.instance, args.log, s,
                                  install_signals=args.runs == 1,
                                  model=None if s.model == AR_DRONE else s.model,
                                  camera=args.camera)
            else:
                r = rehearse(args.scenario, sd, args.controller, args.address, args.log, s,
                             install_signals=args.runs == 1, vehicle=args.vehicle,
                             mode=args.mode, port=args.port)
        except (FirmwareError, HeliportError, ARDroneError, MavlinkError, TrialError,
                RehearsalError, EmulatorError, SitlError, IdentifyError) as exc:
            raise UsageError(str(exc)) from None
        summ = r.trial.summary()
        summ.update(seed=sd, touchdown_error_m=r.error_m, touchdown=r.touchdown, log=r.log)
        if r.targets is not None:
            e, d = r.targets["errors_m"], r.targets["distances_m"]
            near = [x for x, dist in zip(e, d) if dist < IN_VIEW]
            summ["landing_targets"] = {"n": len(e), "error_median_m": _pct(e, 50),
                                       "error_p95_m": _pct(e, 95), "in_view": len(near),
                                       "in_view_error_median_m": _pct(near, 50),
                                       "in_view_error_p95_m": _pct(near, 95)}
        runs.append(summ)
        if not args.json:
            err = "-" if r.error_m is None else f"{1000 * r.error_m:.0f} mm"
            print("\n".join(_trial_lines(f"rehearsal {i + 1}/{args.runs}: {sc.name} / seed "
                                         f"{sd} / {args.controller}; touchdown error {err} "
                                         f"(truth)", summ)), flush=True)
            if r.log:
                print(f"flight log: {r.log}", flush=True)
            lt = summ.get("landing_targets")
            if lt and lt["n"]:
                near = "" if not lt["in_view"] else (
                    f"; with the pad in view ({lt['in_view']}): median "
                    f"{1000 * lt['in_view_error_median_m']:.0f} mm, p95 "
                    f"{1000 * lt['in_view_error_p95_m']:.0f} mm")
                print(f"LANDING_TARGET against the truth: {lt['n']} messages, error median "
                      f"{1000 * lt['error_median_m']:.0f} mm, p95 "
                      f"{1000 * lt['error_p95_m']:.0f} mm{near}", flush=True)
    ok = sum(r["success"] and r["centering"] == "measured" for r in runs)
    lo, hi = wilson_interval(ok, len(runs))
    out = {"scenario": sc.name, "vehicle": args.vehicle, "mode": args.mode,
           "controller": args.controller, "runs": len(runs),
           "success_measured": ok, "wilson95": [lo, hi], "trials": runs}
    if args.json:
        print(json.dumps(out))
    elif len(runs) > 1:
        print(f"{ok}/{len(runs)} landed with measured centering (Wilson 95 %: "
              f"{100 * lo:.1f}-{100 * hi:.1f} %)")
    return 0 if ok == len(runs) else 1


IN_VIEW = 0.4  # m: the vehicle this close to the pad has it in its camera's view (at 1 m)


def _pct(values, q):
    import numpy as np

    return float(np.percentile(values, q)) if len(values) else None


def cmd_replay(args) -> int:
    from ..trials.flightlog import FlightLogError, replay, trial_result

    try:
        r = replay(args.log)
        res = trial_result(args.log) if args.plot is not None else None
    except FlightLogError as exc:
        raise UsageError(str(exc)) from None
    if res is not None:
        res.plot(args.plot)
    out = {"steps": r.steps, "identical": r.identical, "first_difference": r.first_difference,
           "max_abs_difference": r.max_abs_difference, "events_identical": r.events_identical,
           "differences": list(r.differences), "complete": r.complete,
           "incomplete": r.incomplete}
    lines = [f"{args.log}: {r.identical}/{r.steps} steps issue the recorded command, request "
             f"and mode bit for bit; sequencer events "
             f"{'identical' if r.events_identical else 'differ'}"]
    if not r.complete:
        lines.append(f"incomplete log: {r.incomplete}")
    lines += [f"difference: {d}" for d in r.differences[:20]]
    if len(r.differences) > 20:
        lines.append(f"... and {len(r.differences) - 20} more differences")
    if r.differences:
        lines.append(f"largest |command difference| {r.max_abs_difference:.3g}")
    if args.plot is not None:
        lines.append(f"figure: {args.plot}")
    _emit(out, args.json, lines)
    return 0 if r.complete and not r.differences and r.events_identical else 1


def _trial_options(p) -> None:
    from ..control.registry import CONTROLLERS

    p.add_argument("--controller", default="mpc", choices=tuple(CONTROLLERS),
                   help="the landing controller")
    p.add_argument("--max-height", type=number(0, 100, "m"), default=3.5,
                   help="geofence: land when higher above the pad (m; the search climbs to "
                        "2.85 m)")
    p.add_argument("--max-distance", type=number(0, 1000, "m"), default=4.0,
                   help="geofence: land when farther from the pad's estimate (m)")
    p.add_argument("--land-battery", type=number(0, 1, low_open=False), default=0.2,
                   help="land when the battery falls below this fraction")
    p.add_argument("--duration", type=number(0, 3600, "s"), default=120.0,
                   help="the longest flight (s)")
    p.add_argument("--model", type=readable_file,
                   help="the vehicle's identified model (mpc-landing identify); default: the "
                   "AR.Drone's (thesis Sect. 4.2)")
    p.add_argument("--wind-gust-std", type=number(0, 10, "m/s"), default=1.0,
                   help="the gusts the wind filter expects (m/s, 1-sigma): lower on a calm "
                   "site")
    p.add_argument("--latency-search", type=number(0, 1.5, "s", low_open=False), default=0.5,
                   help="the most camera latency beyond the link's the lander looks for, in "
                   "0.05 s steps (s; 0: the frame stamps are taken as exact)")
    p.add_argument("--json", action="store_true")


def cmd_identify(args) -> int:
    from ..protocols.mavlink import MavlinkError
    from ..trials.identify import (ATTITUDE_STD, IdentifyError, IdentifySettings, identify,
                                   identify_sitl)
    from ..world.sitl import SitlError, sitl_binary

    try:
        s = IdentifySettings(altitude=args.altitude, tilt=math.radians(args.tilt))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.out.exists() and not args.out.is_file():
        raise UsageError(f"--out: {args.out} is not a file")
    try:
        if args.vehicle is not None:
            binary = sitl_binary(args.vehicle, args.sitl)
            print(f"identify: {args.vehicle} at speed-up {args.speedup:g} ...", flush=True)
            model, fits, _ = identify_sitl(args.vehicle, binary, args.speedup, s,
                                           instance=args.instance)
        else:
            from ..links.mavlink.client import MavlinkVehicle

            drone = MavlinkVehicle(args.mavlink)
            try:
                drone.connect()
                model, fits, _ = identify(drone, s, name=args.name,
                                          source=f"mpc-landing identify --mavlink {args.mavlink}")
            finally:
                drone.close()
    except (SitlError, MavlinkError, IdentifyError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if args.no_accelerometer:
        model = replace(model, accelerometer=False)
    model.save(args.out, fits)
    out = {"model": str(args.out), "p": list(model.p), "speed_per_tilt": model.speed_per_tilt,
           "tilt_time_constant": model.tilt_time_constant,
           "velocity_time_constant": model.velocity_time_constant,
           "vz_time_constant": model.vz_time_constant,
           "yaw_rate_time_constant": model.yaw_rate_time_constant, "delay": model.delay,
           "odometry_bias_std": model.odometry_bias_std,
           "odometry_bias_tau": model.odometry_bias_tau, "accelerometer": model.accelerometer,
           "fits": fits}
    _emit(out, args.json, [
        f"{model.name}: p = {', '.join(f'{v:.4g}' for v in model.p)}",
        f"  {model.speed_per_tilt:.1f} m/s per rad of tilt; tilt time constant "
        f"{model.tilt_time_constant:.3f} s, velocity {model.velocity_time_constant:.2f} s; "
        f"vertical speed {model.vz_time_constant:.3f} s, yaw rate "
        f"{model.yaw_rate_time_constant:.3f} s; delay {model.delay:.3f} s",
        f"  fits: pitch {fits['pitch_fit_tilt_pct']:.0f} / {fits['pitch_fit_velocity_pct']:.0f} %,"
        f" roll {fits['roll_fit_tilt_pct']:.0f} / {fits['roll_fit_velocity_pct']:.0f} %, "
        f"vz {fits['vz_fit_pct']:.0f} %, yaw {fits['yaw_fit_pct']:.0f} %",
        *([f"  odometry against SITL's truth: {fits['odometry_error_rms_m_s']:.3f} m/s rms, "
           f"correlated over {fits['odometry_error_tau_s']:.1f} s"
           + (" (the pad filter carries it as states)" if model.odometry_bias_std > 0 else "")]
          if "odometry_error_rms_m_s" in fits else []),
        *([f"  attitude against SITL's truth: {fits['attitude_error_rms_rad']:.4f} rad rms"
           + (" (the camera fixes' covariance takes it)" if model.attitude_std > ATTITUDE_STD else "")]
          if "attitude_error_rms_rad" in fits else []),
        f"model file: {args.out} (fly it: --model {args.out})"])
    return 0


def add_parsers(sub) -> None:
    dr = sub.add_parser("drone", help="the vehicle emulators (AR.Drone 2.0, PX4, ArduPilot)")
    dsub = dr.add_subparsers(dest="drone_command", required=True)
    em = dsub.add_parser("emulate", help="a simulated drone behind the AR.Drone SDK protocol "
                         "or MAVLink on a loopback address (JSON events on stdout; it serves "
                         "until SIGINT or SIGTERM)")
    em.add_argument("--address", type=loopback, default="127.0.0.2",
                    help="loopback address to serve")
    em.add_argument("--scenario", default="s0_calm", help="experiments/NAME.toml or a path")
    em.add_argument("--seed", type=seed, default=0, help="the emulated world's seed")
    em.add_argument("--no-video", action="store_true", help="no camera stream")
    em.add_argument("--console", action="store_true",
                    help="read faults from stdin: unplug, plug, silence, speak, battery F, "
                    "report, targets, quit (its end of file ends the console, not the emulator)")
    em.add_argument("--mavlink", metavar="udp:HOST:PORT",
                    help="a MAVLink autopilot instead of the AR.Drone: telemetry to HOST:PORT "
                    "(PX4's companion port: udp:127.0.0.1:14540)")
    em.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                    help="with --mavlink: which autopilot to emulate")
    em.add_argument("--port", type=count(1, 65535), default=14580,
                    help="with --mavlink: the vehicle's own UDP port on --address")
    em.set_defaults(func=cmd_emulate)

    fl = sub.add_parser("fly", help="a live landing trial (AR.Drone 2.0 or a MAVLink vehicle "
                        "+ heliport)")
    fl.add_argument("--drone", default="192.168.1.1", help="the AR.Drone's address")
    fl.add_argument("--mavlink", metavar="udpin:HOST:PORT",
                    help="a PX4 / ArduPilot vehicle instead (udpin:0.0.0.0:14540 listens on "
                    "PX4's companion port; udpout:HOST:PORT sends there)")
    fl.add_argument("--mode", choices=("offboard", "target"), default="offboard",
                    help="offboard: the lander flies; target: the autopilot lands on the "
                    "streamed LANDING_TARGET (MAVLink only)")
    fl.add_argument("--camera", help="with --mavlink: the pad camera: tcp:HOST:PORT (a bare "
                    "H.264 stream), a device number, a file or a URL OpenCV opens")
    fl.add_argument("--robot", metavar="HOST:PORT",
                    help="the ground robot's odometry link (JSON datagrams, docs/mavlink.md)")
    fl.add_argument("--heliport", required=True, help="the heliport's serial port")
    fl.add_argument("--log", type=folder_out, help="write the flight log into this folder")
    fl.add_argument("--prior", help="where the robot says the pad is: X,Y[,VX,VY] "
                    "(pad - drone, world, m and m/s)")
    fl.add_argument("--command-delay", type=number(0, 1, "s", low_open=False), default=0.1,
                    help="the command latency the controllers model (s)")
    fl.add_argument("--video-latency", type=number(0, 2, "s", low_open=False), default=0.075,
                    help="frame capture -> arrival (s): a fix's time is its arrival minus this")
    _trial_options(fl)
    fl.set_defaults(func=cmd_fly)

    rh = sub.add_parser("rehearse", help="rehearse a trial: the drone emulator and the "
                        "heliport firmware on the simulated MCU, through the real links")
    rh.add_argument("--scenario", default="s0_calm", help="experiments/NAME.toml or a path")
    rh.add_argument("--seed", type=seed, default=0, help="the first run's seed")
    rh.add_argument("--runs", type=count(1, 10000), default=1,
                    help="rehearsals, seeds SEED .. SEED + RUNS - 1")
    rh.add_argument("--address", type=loopback, default="127.0.0.2",
                    help="the emulator's loopback address")
    rh.add_argument("--vehicle", choices=("ardrone", "px4", "ardupilot", "ardupilot-sitl",
                                          "px4-sitl"), default="ardrone",
                    help="the AR.Drone or autopilot emulator, or a real autopilot in SITL "
                    "(ArduCopter, PX4 SIH; the binary from --sitl, ARDUPILOT_SITL or PX4_SITL)")
    rh.add_argument("--sitl", help="the SITL binary (arducopter with copter.parm beside it, or "
                    "PX4's bin/px4 with its etc/ beside bin/)")
    rh.add_argument("--speedup", type=number(1, 50, low_open=False), default=5.0,
                    help="SITL: simulated seconds per wall second (the lander steps on the "
                    "autopilot's time)")
    rh.add_argument("--instance", type=count(0, 9), default=0,
                    help="SITL: the instance (its own ports: run several side by side)")
    rh.add_argument("--mode", choices=("offboard", "target"), default="offboard",
                    help="with a MAVLink vehicle: offboard (the lander flies) or target (the "
                    "autopilot lands on LANDING_TARGET)")
    rh.add_argument("--port", type=count(1024, 65535), default=14540,
                    help="with a MAVLink vehicle: the companion's UDP port on 127.0.0.1")
    rh.add_argument("--camera", choices=("model", "render"), default="model",
                    help="SITL: the camera's fixes from the fix model, or frames rendered from "
                    "SITL's truth and read by the fiducial detector")
    rh.add_argument("--log", type=folder_out, help="write each run's flight log here")
    rh.set_defaults(func=cmd_rehearse, command_delay=0.1)
    _trial_options(rh)

    idp = sub.add_parser("identify", help="identify a MAVLink vehicle's responses from step "
                         "commands (the thesis's axis model, Sect. 4.2) into a model file the "
                         "controllers fly (--model)")
    where = idp.add_mutually_exclusive_group(required=True)
    where.add_argument("--vehicle", choices=("ardupilot-sitl", "px4-sitl"),
                       help="a real autopilot in SITL (binary: --sitl, ARDUPILOT_SITL, PX4_SITL)")
    where.add_argument("--mavlink", help="a vehicle's MAVLink endpoint (udpin:HOST:PORT); it "
                       "takes off and flies the steps: give it room")
    idp.add_argument("--sitl", help="the SITL binary")
    idp.add_argument("--speedup", type=number(1, 50, low_open=False), default=5.0,
                     help="SITL: simulated seconds per wall second")
    idp.add_argument("--instance", type=count(0, 9), default=0,
                     help="SITL: the instance (its own ports: beside another run)")
    idp.add_argument("--out", type=Path, required=True, help="the model file to write (TOML)")
    idp.add_argument("--name", default="vehicle", help="the model's name (with --mavlink)")
    idp.add_argument("--altitude", type=number(0.5, 10, "m"), default=2.0,
                     help="where the steps are flown (m)")
    idp.add_argument("--tilt", type=number(0, 17, "deg"), default=6.0,
                     help="the tilt steps (deg)")
    idp.add_argument("--no-accelerometer", action="store_true",
                     help="the wind filter goes without the vehicle's accelerometer (PX4 SIH's "
                     "made the MPC's tilt commands chatter)")
    idp.add_argument("--json", action="store_true")
    idp.set_defaults(func=cmd_identify)

    rp = sub.add_parser("replay", help="re-run the lander on a flight log's inputs")
    rp.add_argument("log", type=readable_file, help="a flight log (.sqlite)")
    rp.add_argument("--plot", type=image_out, help="write the trial's figure here (.png)")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=cmd_replay)
