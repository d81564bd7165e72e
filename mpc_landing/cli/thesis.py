"""The thesis's studies: controller design, the reproduction, the comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import Stages, UsageError, _emit, _floats, folder_out, readable_file, seed


WEIGHT_MAX = 1e8  # LQ weights (navdata units): beyond, the Riccati solve is ill-conditioned


def cmd_tune_lqr(args) -> int:
    from ..control.tuning import dlqr
    from ..model import thesis_axis_model

    q = _floats(args.q, "--q", 3)
    r = _floats(args.r, "--r", 1)[0]
    if min(q) < 0 or max(q) > WEIGHT_MAX:
        raise UsageError(f"--q: weights must be in [0, {WEIGHT_MAX:g}], got {args.q!r}")
    if not 1.0 / WEIGHT_MAX <= r <= WEIGHT_MAX:
        raise UsageError(f"--r: must be in [{1 / WEIGHT_MAX:g}, {WEIGHT_MAX:g}], got {args.r!r}")
    if max(q) / r > WEIGHT_MAX:  # (the Riccati equation's conditioning: q / r)
        raise UsageError(f"--q / --r: at most {WEIGHT_MAX:g}, got {max(q) / r:g}")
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
    from ..control.tuning import critical_parameters, critical_parameters_alg3, takahashi_gains
    from ..model import AxisModel, arx_polynomials, plant32, thesis_axis_model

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
    from ..heliport.study import TablesError, default_cache, read_tables_5_6
    from ..thesis.reproduce import STAGES, TABLES_5_6, reproduce

    tables = Path(args.tables) if args.tables else TABLES_5_6
    try:  # read before the minute of work that needs it (and before --out is made)
        read_tables_5_6(tables)
    except TablesError as exc:
        raise UsageError(f"--tables: {exc}") from None
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"--out: cannot write to {out}: {exc.strerror}") from None
    cache = None if args.no_cache else default_cache()
    entries = reproduce(out, tables, progress=Stages(not args.json, STAGES), cache=cache)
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


def cmd_compare(args) -> int:
    from ..thesis.compare import compare, format_table, plot, scenarios, to_json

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
    Stages(not args.json)(f"every controller on {len(chosen or known)} scenarios of the truth "
                          f"plant")
    results, runs = compare(scenario_names=chosen, seed=args.seed)
    if plots is not None:
        import math

        plot(runs, plots, math.radians(12.0))
    print(to_json(results) if args.json else format_table(results))
    return 0


def add_parsers(sub) -> None:
    tune = sub.add_parser("tune", help="controller design on the thesis models")
    tsub = tune.add_subparsers(dest="what", required=True)
    lqr = tsub.add_parser("lqr", help="LQ gains K1, K2, K3 on the thesis model (navdata units)")
    lqr.add_argument("--q", default="100,100,100", help="diagonal of Q: three numbers >= 0")
    lqr.add_argument("--r", default="1", help="R > 0")
    lqr.add_argument("--json", action="store_true")
    lqr.set_defaults(func=cmd_tune_lqr)
    tk = tsub.add_parser("takahashi", help="critical parameters and Takahashi PID (eq. 25)")
    tk.add_argument("--model", required=True, choices=("drone", "drone-2nd", "plant32"),
                    help="the identified drone axis (Sect. 4.2), its 2nd-order reduction, or "
                    "the thesis's 3rd-order test plant")
    tk.add_argument("--json", action="store_true")
    tk.set_defaults(func=cmd_tune_takahashi)

    rep = sub.add_parser("reproduce", help="recompute the thesis's tables and figures")
    rep.add_argument("--out", type=folder_out, default="report",
                     help="output folder for REPORT.md, reproduction.json and the figures")
    rep.add_argument("--tables", type=readable_file,
                     help="Tables 5-6 CSV (default: the copy in the package, mpc_landing/data/)")
    rep.add_argument("--no-cache", action="store_true",
                     help="recompute the working space (Table 2) even if this code's result "
                     "is in ~/.cache/mpc_landing (12 s of MuJoCo)")
    rep.add_argument("--json", action="store_true")
    rep.set_defaults(func=cmd_reproduce)

    cmp_ = sub.add_parser("compare", help="every controller on the same truth plant")
    cmp_.add_argument("--json", action="store_true")
    cmp_.add_argument("--plots", type=folder_out, help="folder for the figures")
    cmp_.add_argument("--scenario", action="append", help="run only this scenario (repeat)")
    cmp_.add_argument("--seed", type=seed, default=0, help="the truth plant's noise seed")
    cmp_.set_defaults(func=cmd_compare)

