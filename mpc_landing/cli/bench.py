"""Speed benchmarks."""

from __future__ import annotations

import json

from .common import Stages, UsageError, _emit, count, number


def cmd_bench_mpc(args) -> int:
    from ..bench import mpc_bench

    if args.steps < 10:
        raise UsageError(f"--steps: need at least 10 closed-loop steps, got {args.steps}")
    out = mpc_bench(args.steps, args.do_mpc_steps, progress=Stages(not args.json, 3))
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


def cmd_bench_vision(args) -> int:
    from ..bench import vision_bench

    out = vision_bench(args.frames, progress=Stages(not args.json, 2))
    lines = [f"{out['frames']['frames']} frames (640x360) of {out['frames']['landings']} "
             f"landings over real photographs; {out['frames']['machine']}"]
    for k, v in out.items():
        if k == "frames":
            continue
        line = f"{k:<14} median {v['median_ms']:.3f} ms  p99 {v['p99_ms']:.3f} ms"
        if "found" in v:
            line += (f"  found {100 * v['found']:.1f} %  whole-frame searches "
                     f"{100 * v['whole_frame_share']:.0f} % (median "
                     f"{v['whole_frame_median_ms'] or float('nan'):.3f}"
                     f" ms; windowed {v['window_median_ms'] or float('nan'):.3f} ms)  "
                     f"{v['speed_vs_aruco_default']:.2f}x OpenCV ArUco default")
        lines.append(line)
    _emit(out, args.json, lines)
    return 0


def cmd_bench_estimator(args) -> int:
    from ..bench import estimator_bench

    out = estimator_bench(args.steps)
    _emit(out, args.json, [f"{k:<18} median {v['median_us']:.1f} us  p99 {v['p99_us']:.1f} us"
                           for k, v in out.items()])
    return 0


def cmd_bench_loop(args) -> int:
    from ..bench import loop_bench

    out = loop_bench(args.seconds, progress=Stages(not args.json, 2))
    _emit(out, args.json, [f"{k:<7} {v['simulated_s']:.1f} s simulated in {v['wall_s']:.3f} s "
                           f"(median of {v['repeats']}, {v['us_per_step']:.0f} us per step): "
                           f"{v['realtime_factor']:.0f}x real time (best run "
                           f"{v['realtime_factor_best']:.0f}x)" for k, v in out.items()])
    return 0


def add_parsers(sub) -> None:
    bench = sub.add_parser("bench", help="speed benchmarks")
    bsub = bench.add_subparsers(dest="what", required=True)
    bm = bsub.add_parser("mpc", help="per-step MPC solve time against OSQP and do-mpc")
    bm.add_argument("--steps", type=count(2, 10**6), default=1200,
                    help="closed-loop steps (>= 1000 for the issue's figures)")
    bm.add_argument("--do-mpc-steps", type=count(0, 10**6), default=None,
                    help="closed-loop steps for do-mpc (default: --steps)")
    bm.add_argument("--json", action="store_true")
    bm.set_defaults(func=cmd_bench_mpc)
    for name, helptext, opt, kind, default, func in (
            ("vision", "ms per frame of each detector and of OpenCV ArUco", "--frames",
             count(1, 10**5), 480,
             cmd_bench_vision),
            ("estimator", "us per predict and update of the pad filter", "--steps",
             count(1, 10**7), 5000, cmd_bench_estimator),
            ("loop", "simulated seconds per wall second of the full loop", "--seconds",
             number(1.0, 3600.0, "s", low_open=False), 60.0, cmd_bench_loop)):
        b = bsub.add_parser(name, help=helptext)
        b.add_argument(opt, type=kind, default=default, help={
            "--frames": "frames to time, the same frames for each detector",
            "--steps": "filter steps to time",
            "--seconds": "simulated seconds of landing to time"}[opt])
        b.add_argument("--json", action="store_true")
        b.set_defaults(func=func)

