"""Command line: argument parsing only; every command calls library functions.

Errors a user can cause end in one line on stderr naming the problem and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


class UsageError(Exception):
    """A problem with the user's input: reported in one line, exit code 2."""


def _floats(text: str, name: str, count: int | None = None) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if count is not None and len(values) != count:
        raise UsageError(f"{name}: expected {count} comma-separated numbers, got "
                         f"{len(values)} ({text!r})")
    if not all(np.isfinite(values)):
        raise UsageError(f"{name}: values must be finite, got {text!r}")
    return values


def _emit(obj: dict, as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(obj))
    else:
        print("\n".join(lines))


def cmd_tune_lqr(args) -> int:
    from .control.tuning import dlqr
    from .model import thesis_axis_model

    q = _floats(args.q, "--q", 3)
    r = _floats(args.r, "--r", 1)[0]
    if min(q) < 0:
        raise UsageError(f"--q: weights must be >= 0, got {args.q!r}")
    if r <= 0:
        raise UsageError(f"--r: must be > 0, got {args.r!r}")
    model = thesis_axis_model()
    K, _, poles = dlqr(model.F, model.G, np.diag(q), [[r]])
    k = K.ravel()
    out = {"K1": float(-k[2]), "K2": float(-k[1]), "K3": float(k[0]),
           "poles": [[float(p.real), float(p.imag)] for p in poles],
           "units": "navdata: K1 mdeg/mm, K2 mdeg/(mm/s), K3 mdeg/mdeg; u = K1 e - K2 v - K3 "
                    "pitch (thesis model, Sect. 4.3)"}
    _emit(out, args.json, [f"K1 = {out['K1']:.4f}  (position, mdeg/mm)",
                           f"K2 = {out['K2']:.4f}  (velocity, mdeg/(mm/s))",
                           f"K3 = {out['K3']:.4f}  (pitch)",
                           "closed-loop poles: " + ", ".join(f"{complex(*p):.5g}"
                                                             for p in out["poles"])])
    return 0


def cmd_tune_takahashi(args) -> int:
    from .control.tuning import critical_parameters, critical_parameters_alg3, takahashi_gains
    from .model import AxisModel, arx_polynomials, plant32, thesis_axis_model

    if args.model == "plant32":
        A, B = plant32()
        T0 = 1.0  # the plant (32) is given per sample
        cp = critical_parameters(A, B, T0)
        method = "robust frequency crossing, T0 = 1 step"
    else:
        m = thesis_axis_model()
        T0 = m.Ts
        if args.model == "drone-2nd":
            sub = AxisModel(m.F[:2, :2], m.G[:2], [[0.0, 1.0]], [[0.0]], m.Ts, "navdata")
            A, B = arx_polynomials(sub)
            cp = critical_parameters_alg3(A[1], A[2], -B[1], -B[2], T0)
            method = "Alg. 3 on pitch -> velocity (reverse acting)"
        else:
            A, B = arx_polynomials(m)
            cp = critical_parameters(A, -B, T0)
            method = "robust frequency crossing on pitch -> position (reverse acting)"
    g = takahashi_gains(cp.K_PK, cp.T_K, T0)
    out = {"K_PK": cp.K_PK, "T_K": cp.T_K, "K_P": g.K_P, "T_I": g.T_I, "T_D": g.T_D,
           "T0": T0, "model": args.model, "method": method}
    _emit(out, args.json, [f"{args.model}: {method}",
                           f"K_PK = {cp.K_PK:.5g}, T_K = {cp.T_K:.5g} s",
                           f"K_P = {g.K_P:.5g}, T_I = {g.T_I:.5g} s, T_D = {g.T_D:.5g} s "
                           "(eq. 25)"])
    return 0


def cmd_reproduce(args) -> int:
    from .heliport.study import TablesError, read_tables_5_6
    from .thesis.reproduce import TABLES_5_6, reproduce

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"--out: cannot write to {out}: {exc.strerror}") from None
    tables = Path(args.tables) if args.tables else TABLES_5_6
    try:  # read before the minute of work that needs it
        read_tables_5_6(tables)
    except TablesError as exc:
        raise UsageError(f"--tables: {exc}") from None
    entries = reproduce(out, tables)
    n_match = sum(e.match is True for e in entries)
    differ = [e for e in entries if e.match is False]
    summary = {"out": str(out), "entries": len(entries), "match": n_match,
               "differ": [e.name for e in differ], "report": str(out / "REPORT.md")}
    lines = [f"{len(entries)} entries: {n_match} match, {len(differ)} differ"]
    lines += [f"  differs: {e.name}: thesis {e.thesis}, ours {e.ours} ({e.note})"
              for e in differ]
    lines.append(f"report: {out / 'REPORT.md'}")
    _emit(summary, args.json, lines)
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message."""

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def cmd_compare(args) -> int:
    from .thesis.compare import compare, format_table, plot, scenarios, to_json

    known = [sc.name for sc in scenarios()]
    chosen = args.scenario or None
    for name in chosen or []:
        if name not in known:
            raise UsageError(f"--scenario: unknown scenario {name!r} (one of {', '.join(known)})")
    plots = Path(args.plots) if args.plots else None
    if plots is not None:
        try:
            plots.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"--plots: cannot create {plots}: {exc.strerror}") from None
    results, runs = compare(scenario_names=chosen, seed=args.seed)
    if plots is not None:
        import math

        plot(runs, plots, math.radians(12.0))
    print(to_json(results) if args.json else format_table(results))
    return 0


def cmd_bench_mpc(args) -> int:
    from .bench import mpc_bench

    if args.steps < 10:
        raise UsageError(f"--steps: need at least 10 closed-loop steps, got {args.steps}")
    out = mpc_bench(args.steps, args.do_mpc_steps)
    if args.json:
        print(json.dumps(out))
        return 0
    p = out["problem"]
    print(f"landing MPC: {p['steps']}-step horizon ({p['horizon_s']} s), blocks {p['blocks']},"
          f" {p['variables']} variables, {p['constraint_rows']} rows, {p['solver']}")
    for key in ("mpc", "mpc_qp_call", "osqp", "do_mpc"):
        r = out[key]
        if "missing" in r:
            print(f"  {key:<12} {r['missing']}")
            continue
        ratio = f"  ({r['ratio_to_mpc']:.0f}x ours)" if "ratio_to_mpc" in r else ""
        print(f"  {key:<12} median {r['median_ms']:.4f} ms  p99 {r['p99_ms']:.4f} ms  over "
              f"{r['steps']} steps{ratio}")
    return 0


def _pose(text: str):
    from .vision.camera import Pose

    x, y, z, yaw = _floats(text, "--pose", 4)
    if not 0.05 <= z <= 10.0:
        raise UsageError(f"--pose: height z = {z} m is outside the camera's reach "
                         "(0.05 .. 10 m above the pad)")
    return Pose(x, y, z, 0.0, 0.0, yaw)


def _camera(name: str):
    from .vision.camera import CAMERAS

    if name not in CAMERAS:
        raise UsageError(f"--camera: unknown camera {name!r} (one of {', '.join(CAMERAS)})")
    return CAMERAS[name]


def cmd_vision_render(args) -> int:
    import cv2

    from .vision.render import Lighting, RenderSettings, render, true_center_px

    pose = _pose(args.pose)
    cam = _camera(args.camera)
    img = render(pose, RenderSettings(camera=cam), lighting=Lighting(gain=args.gain),
                 noise_std=args.noise, rng=np.random.default_rng(args.seed))
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"--out: folder {out.parent} does not exist")
    if not cv2.imwrite(str(out), img):
        raise UsageError(f"--out: cannot write an image to {out} (use .png or .jpg)")
    c = true_center_px(pose, cam)
    _emit({"out": str(out), "center_px": [float(v) for v in c]}, args.json,
          [f"wrote {out} ({cam.width}x{cam.height}); pad centre at pixel "
           f"({c[0]:.2f}, {c[1]:.2f})"])
    return 0


def cmd_vision_detect(args) -> int:
    import cv2

    from .vision.detect import DETECTORS

    path = Path(args.image)
    if not path.is_file():
        raise UsageError(f"IMAGE: {path} not found")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise UsageError(f"IMAGE: {path} is not a readable image")
    cam = _camera(args.camera)
    result = {"found": False, "center_px": None, "yaw_rad": None, "markers": []}
    lines = []
    names = list(DETECTORS) if args.detector == "both" else [args.detector]
    for name in names:
        try:
            fix = DETECTORS[name](cam).detect(img)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if fix is None:
            lines.append(f"{name}: no pad")
            continue
        lines.append(f"{name}: centre ({fix.center_px[0]:.2f}, {fix.center_px[1]:.2f}) px, "
                     f"yaw {'-' if fix.yaw is None else f'{fix.yaw:.4f} rad'}, markers "
                     f"{', '.join(fix.markers)}")
        if not result["found"]:
            result = fix.to_dict()
        result.setdefault("detections", {})[name] = fix.to_dict()
    _emit(result, args.json, lines)
    return 0


def cmd_vision_calibrate(args) -> int:
    from .vision.fixmodel import calibrate

    out = calibrate(args.detector, args.frames, seed=args.seed)
    lines = [f"{args.detector}: {args.frames} rendered frames per height (seed {args.seed})",
             "  height m  detected  rms px  p99 px  outliers"]
    lines += [f"  {r['height_m']:8.2f}  {r['detection_rate']:8.2f}  {r['rms_px']:6.2f}  "
              f"{r['p99_px']:6.2f}  {r['outlier_rate']:8.3f}" for r in out["heights"]]
    lines.append(f"  sigma_px(h) = {out['sigma_px_a']:.3f} + {out['sigma_px_b']:.3f} h")
    _emit(out, args.json, lines)
    return 0


def cmd_bench_vision(args) -> int:
    from .bench import vision_bench

    out = vision_bench(args.frames)
    _emit(out, args.json, [f"{k:<22} median {v['median_ms']:.3f} ms  p99 {v['p99_ms']:.3f} ms  "
                           f"detected {100 * v['detection_rate']:.0f} %" for k, v in out.items()])
    return 0


def cmd_bench_estimator(args) -> int:
    from .bench import estimator_bench

    out = estimator_bench(args.steps)
    _emit(out, args.json, [f"{k:<18} median {v['median_us']:.1f} us  p99 {v['p99_us']:.1f} us"
                           for k, v in out.items()])
    return 0


def cmd_heliport_sim(args) -> int:
    import signal
    import time

    from .heliport.firmware import FirmwareError, SimulatedHeliport

    try:
        sim = SimulatedHeliport(speed=args.speed).start()
    except FirmwareError as exc:
        raise UsageError(str(exc)) from None
    print(f"PORT {sim.port}", flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    try:
        while not stop and sim.running:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        sim.stop()
    return 0


def cmd_heliport(args) -> int:
    from .heliport.client import HeliportClient, HeliportError

    try:
        with HeliportClient(args.port, timeout=args.timeout) as h:
            if args.action == "status":
                st = h.status()
                _emit({"status": st.letter, "meaning": st.name.lower()}, args.json,
                      [f"{st.letter} ({st.name.lower().replace('_', ' ')})"])
            elif args.action == "positions":
                p = h.positions()
                _emit({"positions": list(p)}, args.json, [" ".join(map(str, p))])
            elif args.action == "set":
                vals = args.values
                if len(vals) != 4:
                    raise UsageError(f"set: expected four positions A B C D, got {len(vals)}")
                try:
                    ints = [int(v) for v in vals]
                except ValueError:
                    raise UsageError(f"set: positions must be integers 0..255, got "
                                     f"{' '.join(vals)}") from None
                try:
                    h.set_positions(*ints)
                except ValueError as exc:
                    raise UsageError(f"set: {exc}") from None
                _emit({"sent": "I", "positions": ints}, args.json, ["sent I " + " ".join(vals)])
            else:
                getattr(h, args.action)()
                letter = {"open": "O", "close": "C", "detach": "D"}[args.action]
                _emit({"sent": letter}, args.json, [f"sent {letter}"])
    except HeliportError as exc:
        raise UsageError(str(exc)) from None
    return 0


def cmd_heliport_workspace(args) -> int:
    from .heliport.mechanics import MechanicsParams
    from .heliport.study import workspace_table

    rows = workspace_table(MechanicsParams(), sequence="thesis")
    rows += workspace_table(MechanicsParams(), sequence="improved")
    if args.json:
        print(json.dumps(rows))
        return 0
    print("simulated working space (hull centre, first attempt) against Table 2")
    print("sequence   yaw deg   side mm   thesis mm   difference")
    for r in rows:
        print(f"{r['sequence']:<9}  {r['yaw_deg']:7d}   {r['side_mm']:7.0f}   "
              f"{r['thesis_mm']:9.0f}   "
              f"{100 * (r['side_mm'] - r['thesis_mm']) / r['thesis_mm']:+9.1f} %")
    return 0


def cmd_land(args) -> int:
    from .heliport.client import HeliportClient, HeliportError
    from .heliport.firmware import FirmwareError, SimulatedHeliport
    from .heliport.protocol import Status
    from .heliport.link import SerialHeliport
    from .loop import run_landing
    from .sim.scenario import Scenario, ScenarioError

    try:
        scenario = Scenario.load(args.scenario)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    plot = Path(args.plot) if args.plot else None
    if plot is not None and not plot.parent.is_dir():
        raise UsageError(f"--plot: folder {plot.parent} does not exist")
    if args.seeds is not None:
        from .loop import seed_study

        if args.seeds < 1 or args.heliport != "model":
            raise UsageError("--seeds: a positive count, with the model heliport")
        out = seed_study(scenario, args.controller, args.seeds, camera=args.camera)
        err_m, err_w = out["touchdown_error_median_m"], out["touchdown_error_worst_m"]
        _emit(out, args.json, [
            f"{scenario.name} / {args.controller}: {out['success']}/{args.seeds} landed and "
            f"verified, {out['centered']} centered; touchdown error median "
            f"{'-' if err_m is None else f'{1000 * err_m:.0f} mm'}, worst "
            f"{'-' if err_w is None else f'{1000 * err_w:.0f} mm'}",
            "failures: " + ("; ".join(out["failures"]) or "none")])
        return 0
    try:
        if args.heliport == "firmware":
            speed = 4.0
            with SimulatedHeliport(speed=speed) as sim:
                with HeliportClient(sim.port, timeout=3.0) as client:
                    client.wait_for(Status.CLOSED, 20.0)  # the power-up sequence
                    result = run_landing(scenario, args.controller, args.seed,
                                         heliport=SerialHeliport(client, speed),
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
    lines.append(f"success {summ['success']}, centered {summ['centered']}, touchdown error "
                 f"{err_s}, yaw offset {yaw_s}, {summ['duration_s']:.1f} s{fail_s}")
    if plot is not None:
        lines.append(f"figure: {plot}")
    _emit(summ, args.json, lines)
    return 0 if result.success else 1


def cmd_bench_loop(args) -> int:
    from .bench import loop_bench

    out = loop_bench(args.seconds)
    _emit(out, args.json, [f"{k:<7} {v['simulated_s']:.1f} s simulated in {v['wall_s']:.3f} s "
                           f"(median of {v['repeats']}, {v['us_per_step']:.0f} us per step): "
                           f"{v['realtime_factor']:.0f}x real time (best run "
                           f"{v['realtime_factor_best']:.0f}x)" for k, v in out.items()])
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .control.registry import CONTROLLERS

    p = _Parser(prog="mpc-landing", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    tune = sub.add_parser("tune", help="controller design on the thesis models")
    tsub = tune.add_subparsers(dest="what", required=True)
    lqr = tsub.add_parser("lqr", help="LQ gains K1, K2, K3 on the thesis model (navdata units)")
    lqr.add_argument("--q", default="100,100,100", help="diagonal of Q: three numbers >= 0")
    lqr.add_argument("--r", default="1", help="R > 0")
    lqr.add_argument("--json", action="store_true")
    lqr.set_defaults(func=cmd_tune_lqr)
    tk = tsub.add_parser("takahashi", help="critical parameters and Takahashi PID (eq. 25)")
    tk.add_argument("--model", required=True, choices=("drone", "drone-2nd", "plant32"))
    tk.add_argument("--json", action="store_true")
    tk.set_defaults(func=cmd_tune_takahashi)

    rep = sub.add_parser("reproduce", help="recompute the thesis's tables and figures")
    rep.add_argument("--out", default="report", help="output folder (default: report)")
    rep.add_argument("--tables", help="Tables 5-6 CSV (default: the copy in the package, mpc_landing/data/)")
    rep.add_argument("--json", action="store_true")
    rep.set_defaults(func=cmd_reproduce)

    cmp_ = sub.add_parser("compare", help="every controller on the same truth plant")
    cmp_.add_argument("--json", action="store_true")
    cmp_.add_argument("--plots", help="folder for the figures")
    cmp_.add_argument("--scenario", action="append", help="run only this scenario (repeat)")
    cmp_.add_argument("--seed", type=int, default=0)
    cmp_.set_defaults(func=cmd_compare)

    bench = sub.add_parser("bench", help="speed benchmarks")
    bsub = bench.add_subparsers(dest="what", required=True)
    bm = bsub.add_parser("mpc", help="per-step MPC solve time against OSQP and do-mpc")
    bm.add_argument("--steps", type=int, default=1200, help="closed-loop steps (>= 1000 for "
                    "the issue's figures)")
    bm.add_argument("--do-mpc-steps", type=int, default=None,
                    help="closed-loop steps for do-mpc (default: --steps)")
    bm.add_argument("--json", action="store_true")
    bm.set_defaults(func=cmd_bench_mpc)
    for name, helptext, opt, kind, default, func in (
            ("vision", "ms per frame of each detector", "--frames", int, 200,
             cmd_bench_vision),
            ("estimator", "us per predict and update of the pad filter", "--steps", int, 5000,
             cmd_bench_estimator),
            ("loop", "simulated seconds per wall second of the full loop", "--seconds", float,
             60.0, cmd_bench_loop)):
        b = bsub.add_parser(name, help=helptext)
        b.add_argument(opt, type=kind, default=default)
        b.add_argument("--json", action="store_true")
        b.set_defaults(func=func)

    vis = sub.add_parser("vision", help="bottom-camera images and pad detection")
    vsub = vis.add_subparsers(dest="what", required=True)
    vr = vsub.add_parser("render", help="render a synthetic bottom-camera image")
    vr.add_argument("--pose", required=True, help="x,y,z,yaw of the drone over the pad (m, rad)")
    vr.add_argument("--out", required=True)
    vr.add_argument("--camera", default="ardrone2-bottom")
    vr.add_argument("--gain", type=float, default=1.0, help="lighting gain")
    vr.add_argument("--noise", type=float, default=0.0, help="sensor noise, grey levels")
    vr.add_argument("--seed", type=int, default=0)
    vr.add_argument("--json", action="store_true")
    vr.set_defaults(func=cmd_vision_render)
    vd = vsub.add_parser("detect", help="find the pad in an image")
    vd.add_argument("image")
    vd.add_argument("--detector", choices=("fiducial", "blob", "both"), default="both")
    vd.add_argument("--camera", default="ardrone2-bottom")
    vd.add_argument("--json", action="store_true")
    vd.set_defaults(func=cmd_vision_detect)
    vc = vsub.add_parser("calibrate", help="fit the fast camera model on rendered frames")
    vc.add_argument("--detector", choices=("fiducial", "blob"), default="fiducial")
    vc.add_argument("--frames", type=int, default=40, help="frames per height")
    vc.add_argument("--seed", type=int, default=0)
    vc.add_argument("--json", action="store_true")
    vc.set_defaults(func=cmd_vision_calibrate)

    hp = sub.add_parser("heliport", help="the heliport: simulated MCU and serial commands")
    hsub = hp.add_subparsers(dest="what", required=True)
    hs = hsub.add_parser("sim", help="run the firmware on a simulated ATmega8; prints PORT")
    hs.add_argument("--speed", type=float, default=1.0, help="times real time")
    hs.set_defaults(func=cmd_heliport_sim)
    ld = sub.add_parser("land", help="fly one simulated landing")
    ld.add_argument("--controller", default="mpc", choices=tuple(CONTROLLERS),
                    help="; ".join(f"{k}: {v.description}" for k, v in CONTROLLERS.items()))
    ld.add_argument("--scenario", default="moving", help="experiments/NAME.toml or a path")
    ld.add_argument("--seed", type=int, default=0)
    ld.add_argument("--camera", choices=("model", "render"), default="model")
    ld.add_argument("--heliport", choices=("model", "firmware"), default="model")
    ld.add_argument("--plot", help="write the figure here (.png)")
    ld.add_argument("--seeds", type=int, help="fly seeds 0..N-1 and print the statistics")
    ld.add_argument("--json", action="store_true")
    ld.set_defaults(func=cmd_land)

    hw = hsub.add_parser("workspace", help="simulated working space per yaw (Table 2)")
    hw.add_argument("--json", action="store_true")
    hw.set_defaults(func=cmd_heliport_workspace)
    for action in ("status", "positions", "open", "close", "detach", "set"):
        ha = hsub.add_parser(action, help=f"{action} (serial command)")
        if action == "set":
            ha.add_argument("values", nargs="*", help="four positions 0 (open) .. 255 (closed)")
        ha.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
        ha.add_argument("--timeout", type=float, default=2.0)
        ha.add_argument("--json", action="store_true")
        ha.set_defaults(func=cmd_heliport, action=action)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed one line of usage error
        return 2 if exc.code else 0
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"mpc-landing: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
