"""The self-tuning regulator's retuning (issue 33): S0 landings with the critical parameters
recomputed at every sample against when the RLS estimate has moved (``retune_tol``), and the
figure of why the first fails: the PID gain that every-sample retuning dithers.

    .venv/bin/python benchmarks/stc_retune.py [SEEDS] [--out DIR] [--tols 0,1e-4]
    .venv/bin/python benchmarks/stc_retune.py 20 --scales 0.9,0.95,1,1.05,1.1   # frozen gains

Per tolerance: landed (Wilson 95 %), the touchdown error, the CPU seconds per landing (median,
max: ``time.process_time``, one process, one landing at a time) and the retunes per landing.
Writes ``stc_retune.json`` and ``stc_retune.png`` into ``--out`` (default ``out/stc``).
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from unittest.mock import patch

import numpy as np

from mpc_landing.cli.common import Parser, Stages, count, folder_out
from mpc_landing.control import stc as stc_module
from mpc_landing.stats import wilson_interval
from mpc_landing.trials.simulated import run_landing
from mpc_landing.world.scenario import Scenario


class Recorder:
    """Every STC step's diagnostics per regulator (the x and y axes), by wrapping step."""

    def __init__(self):
        self.traces: dict[int, list] = {}
        self._step = stc_module.SelfTuningRegulator.step

    def __enter__(self):
        rec = self

        def step(reg, t, measurement, reference):
            u = rec._step(reg, t, measurement, reference)
            d = reg.diagnostics
            rec.traces.setdefault(id(reg), []).append((t, d.K_P, d.K_PK, d.retuned, u))
            return u

        stc_module.SelfTuningRegulator.step = step
        return self

    def __exit__(self, *exc):
        stc_module.SelfTuningRegulator.step = self._step


@contextmanager
def stc_variant(tol: float, scale: float = 1.0):
    """Every SelfTuningRegulator built inside with ``retune_tol = tol`` and its K_P times
    ``scale`` (the eq. (25) gains otherwise as computed)."""
    cls = stc_module.SelfTuningRegulator
    init, gains = cls.__init__, cls._gains

    def scaled(reg, theta):
        g = gains(reg, theta)
        return None if g is None else (g[0] * scale, g[1], g[2])

    with patch.object(cls, "__init__", lambda reg, st: init(reg, replace(st, retune_tol=tol))), \
            patch.object(cls, "_gains", scaled):
        yield


def landing(sc, seed: int, tol: float):
    """One landing with ``retune_tol = tol``; (result, CPU s, traces)."""
    with stc_variant(tol), Recorder() as rec:
        t0 = time.process_time()
        r = run_landing(sc, "stc", seed, mechanics="surrogate")
        cpu = time.process_time() - t0
    return r, cpu, list(rec.traces.values())


def frozen(sc, seeds: int, scale: float) -> int:
    """Landings with the gains computed once (on the prior) and K_P times ``scale``."""
    with stc_variant(0.5, scale):
        return sum(run_landing(sc, "stc", s, mechanics="surrogate").success
                   for s in range(seeds))


def _numbers(text: str) -> list[float]:
    """Comma-separated numbers >= 0 (the tolerances, the gain factors)."""
    import argparse
    import math

    try:
        out = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None
    if not out or not all(math.isfinite(x) and x >= 0 for x in out):
        raise argparse.ArgumentTypeError(f"numbers must be finite and >= 0, got {text!r}")
    return out


def main(argv: list[str]) -> int:
    ap = Parser(prog="stc_retune", description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=count(), nargs="?", default=30, help="seeds 0..N-1")
    ap.add_argument("--tols", type=_numbers, default=[0.0, 1e-4],
                    help="retune tolerances, comma-separated")
    ap.add_argument("--out", type=folder_out, default=Path("out/stc"), help="output folder")
    ap.add_argument("--trace-seed", type=int, default=1, help="the seed whose gains are drawn")
    ap.add_argument("--scales", type=_numbers,
                    help="instead: frozen gains, K_P times each of these")
    args = ap.parse_args(argv)
    sc = Scenario.load("s0_calm")
    if args.scales:
        for f in args.scales:
            ok = frozen(sc, args.seeds, f)
            lo, hi = wilson_interval(ok, args.seeds)
            print(f"frozen gains, K_P x {f:g}: {ok}/{args.seeds} landed "
                  f"({100 * lo:.1f}-{100 * hi:.1f} %)", flush=True)
        return 0
    tols = args.tols
    say = Stages(True, len(tols))
    rows, traces = {}, {}
    for tol in tols:
        say(f"retune_tol {tol:g}: {args.seeds} landings")
        rs = []
        for seed in range(args.seeds):
            r, cpu, tr = landing(sc, seed, tol)
            tuned = sum(sum(x[3] for x in t) for t in tr)
            rs.append({"seed": seed, "success": bool(r.success), "cpu_s": cpu,
                       "retunes": int(tuned), "steps": len(r.t),
                       "error_m": r.touchdown_error_m if r.success else None,
                       "failure": r.failure})
            if seed == args.trace_seed:
                traces[tol] = (tr, r)
        rows[tol] = rs
    out = {}
    for tol, rs in rows.items():
        ok = sum(r["success"] for r in rs)
        lo, hi = wilson_interval(ok, len(rs))
        errs = [r["error_m"] for r in rs if r["error_m"] is not None]
        cpu = [r["cpu_s"] for r in rs]
        out[f"{tol:g}"] = {"landed": ok, "of": len(rs), "wilson95": [lo, hi],
                           "error_median_m": float(np.median(errs)) if errs else None,
                           "error_p95_m": float(np.percentile(errs, 95)) if errs else None,
                           "cpu_median_s": float(np.median(cpu)), "cpu_max_s": max(cpu),
                           "retunes_median": float(np.median([r["retunes"] for r in rs])),
                           "landings": rs}
        print(f"retune_tol {tol:g}: {ok}/{len(rs)} landed ({100 * lo:.1f}-{100 * hi:.1f} %), "
              f"error median {1000 * (out[f'{tol:g}']['error_median_m'] or float('nan')):.0f}"
              f" mm; CPU per landing median {np.median(cpu):.2f} s, max {max(cpu):.2f} s; "
              f"retunes median {out[f'{tol:g}']['retunes_median']:.0f}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "stc_retune.json").write_text(json.dumps(out, indent=1))
    plot(traces, args.trace_seed, args.out / "stc_retune.png")
    print(f"wrote {args.out / 'stc_retune.json'} and {args.out / 'stc_retune.png'}")
    return 0


def drift(K_P: np.ndarray, u: np.ndarray) -> np.ndarray:
    """What the gain changes put into the incremental (Takahashi, eq. 24) command: ``u(k) =
    u(k-1) + K_P(k) b(k)`` sums to ``u(0) + sum K_P(j) b(j)``; at a fixed gain it would be
    ``u(0) + K_P(0) sum b(j)``.  Returns the difference (the regulator's u is not clipped)."""
    b = np.diff(u) / K_P[1:]
    return np.concatenate([[0.0], np.cumsum((K_P[1:] - K_P[0]) * b)])


def plot(traces, seed: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for i, (tol, (tr, r)) in enumerate(sorted(traces.items())):
        x = np.array(tr[0], dtype=float)  # (the x-axis regulator)
        how = "every sample (retune_tol 0)" if tol == 0 else f"when theta moved > {tol:g}"
        label = f"{how}: {'landed' if r.success else r.failure}"
        ax[0].plot(x[:, 0], x[:, 2], color=f"C{i}", lw=0.8, label=label)
        ax[1].plot(x[:, 0], np.degrees(x[:, 4]), color=f"C{i}", lw=0.6, alpha=0.8)
        if tol == 0:  # the incremental law's sum of K_P(k) x bracket(k) at a fixed K_P
            ax[1].plot(x[:, 0], np.degrees(drift(x[:, 1], x[:, 4])), color="k", lw=1.2,
                       ls="--", label="its drift: the command minus the same increments at "
                       "the first K_P")
            ax[1].legend(fontsize=8, loc="lower right")
        dist = np.hypot(*(r.drone[:, :2] - r.pad).T)
        ax[2].plot(r.t, dist, color=f"C{i}", lw=1.0)
    ax[0].set_ylabel("critical gain K_PK of\nthe RLS estimate (rad/m)")
    ax[1].set_ylabel("x-axis PID command\n(deg of pitch)")
    ax[2].set_ylabel("horizontal distance\nto the pad, truth (m)")
    ax[2].set_xlabel("t (s)")
    ax[0].set_title(f"STC on S0 (standing pad), seed {seed}: the critical gain of the "
                    f"near-integrating ARX(3,3) estimate", fontsize=9)
    ax[0].legend(fontsize=8, loc="upper right")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
