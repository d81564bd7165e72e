"""Success edges of the landing (issue 12): success rate (Wilson 95 %) against pad speed,
camera latency, gust strength and steady cross wind, one at a time from the straight-driving
pad of ``experiments/moving.toml`` (camera model).  Writes ``edges.csv`` and ``edges.png``
into ``--out`` (``out/edges``, git-ignored: ``--out docs`` replaces the committed ones).

    .venv/bin/python benchmarks/edges.py [SEEDS] [WORKERS] [CONTROLLER ...] [--out DIR]
    .venv/bin/python benchmarks/edges.py --plot docs/edges.csv   # redraw a CSV's figure
    .venv/bin/python benchmarks/edges.py --plot A.csv B.csv --out docs   # join runs, draw
    .venv/bin/python benchmarks/edges.py 100 2 --sweep robot_speed:2.5,3,3.5   # chosen points
    .venv/bin/python benchmarks/edges.py 100 2 mpc --oracle    # what the plant allows

``--oracle`` flies the same plant with the lander reading the true wind (the plant's air
velocity as the navdata in hand sensed it, as in ``s1_budget.py``) and ideal sensing (no
camera latency, drop-outs or outliers, 30 Hz; exact plant gain; noise-free navdata): a
diagnostic only a simulation can run, whose edge is what the plant and the 12 deg tilt limit
allow.  (Its camera latency is 0, so it has no latency curve.)  The figure draws the steady
speed the 12 deg tilt holds against the drag (the identified 17.2 m/s per rad x 0.209 rad =
3.6 m/s) on the pad-speed and wind panels, and the pad filter's history (fixes later than it
are refused) on the latency panel.
"""

from __future__ import annotations

import csv
import sys
from dataclasses import replace
from pathlib import Path

from mpc_landing.cli.common import Parser, controller, count, folder_out, readable_file
from mpc_landing.onboard.estimation import EstimatorSettings
from mpc_landing.study.seeds import seed_statistics
from mpc_landing.world.scenario import Scenario

SWEEPS = {  # (0.25 m/s and 0.1 s steps around each cliff, issue 34)
    "robot_speed": ("pad speed (m/s)", (0.5, 1.0, 1.5, 2.0, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75)),
    "camera_latency": ("camera latency (s)", (0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3,
                                              1.4, 1.5, 1.6)),
    "gust_std": ("gust std (m/s)", (0.0, 0.5, 1.0, 1.25, 1.5, 1.75, 2.0)),
    "wind_mean": ("steady cross wind (m/s)", (0.0, 1.0, 2.0, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75)),
}


def main(argv: list[str]) -> int:
    ap = Parser(prog="edges", description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=count(), nargs="?", default=100)
    ap.add_argument("workers", type=count(1, 256), nargs="?", default=2)
    ap.add_argument("controllers", type=controller, nargs="*", metavar="CONTROLLER")
    ap.add_argument("--plot", type=readable_file, metavar="CSV", nargs="+",
                    help="only redraw the figure of these CSVs, joined (into --out, with the "
                         "joined edges.csv)")
    ap.add_argument("--out", type=folder_out, default=Path("out/edges"),
                    help="folder for edges.csv and edges.png")
    ap.add_argument("--sweep", action="append", metavar="KEY:V1,V2,...",
                    help=f"only these points of a sweep (repeat; keys {', '.join(SWEEPS)})")
    ap.add_argument("--oracle", action="store_true",
                    help="the lander reads the true wind, the sensing is ideal (see above)")
    args = ap.parse_args(argv)
    sweeps = SWEEPS
    if args.sweep:
        sweeps = {}
        for item in args.sweep:
            key, _, vals = item.partition(":")
            if key not in SWEEPS:
                ap.error(f"--sweep: unknown key {key!r} (one of {', '.join(SWEEPS)})")
            try:
                sweeps[key] = (SWEEPS[key][0], tuple(float(v) for v in vals.split(",")))
            except ValueError:
                ap.error(f"--sweep {item!r}: values must be numbers")
    docs = args.out
    docs.mkdir(parents=True, exist_ok=True)
    if args.plot:
        rows = []
        for path in args.plot:
            with open(path) as f:
                rows += [{**r, "value": float(r["value"]), "seeds": int(r["seeds"]),
                          "success": int(r["success"]), "wilson_low": float(r["wilson_low"]),
                          "wilson_high": float(r["wilson_high"])} for r in csv.DictReader(f)]
        if not rows:
            ap.error("--plot: the CSVs hold no rows")
        if len(args.plot) > 1:
            write_csv(rows, docs / "edges.csv")
        return plot(rows, docs, list(dict.fromkeys(r["controller"] for r in rows)),
                    rows[0]["seeds"])
    seeds, workers = args.seeds, args.workers
    controllers = args.controllers or ["mpc", "lqr-i"]
    base = Scenario.load("moving")
    if args.oracle:
        import s1_budget  # (the oracle lander and world: patched in before the pools fork)
        import mpc_landing.trials.simulated as loop

        loop.SimWorld = s1_budget._RecordedWorld
        loop.Lander = s1_budget._OracleLander
        base = replace(base, **s1_budget.IDEAL)
        sweeps = {k: v for k, v in sweeps.items() if k != "camera_latency"}
    suffix = " oracle" if args.oracle else ""
    rows = []
    for key, (label, values) in sweeps.items():
        for v in values:
            sc = replace(base, name=f"edge-{key}-{v}",
                         **{key: (0.0, v) if key == "wind_mean" else v})
            for c in controllers:
                out = seed_statistics(sc, c, seeds, workers=workers)
                lo, hi = out["success_wilson95"]
                rows.append({"parameter": key, "value": v, "controller": c + suffix, "seeds": seeds,
                             "success": out["success"], "wilson_low": lo, "wilson_high": hi,
                             "error_p95_m": out["touchdown_error_p95_m"]})
                print(f"{key} = {v:g}  {c:7s} {out['success']}/{seeds} "
                      f"({100 * lo:.1f}-{100 * hi:.1f} %)", flush=True)
    write_csv(rows, docs / "edges.csv")
    return plot(rows, docs, [c + suffix for c in controllers], seeds)


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def behind(rows: list[dict], a: str = "mpc", b: str = "lqr-i") -> list[tuple[str, float]]:
    """The points (parameter, value) where ``a`` lands fewer than ``b`` or its Wilson interval
    lies below ``b``'s (issue 34's "never behind")."""
    at = {(r["parameter"], float(r["value"]), r["controller"]): r for r in rows}
    out = []
    for (key, v, c), r in at.items():
        other = at.get((key, v, b))
        if c == a and other is not None and (
                int(r["success"]) < int(other["success"])
                or float(r["wilson_high"]) < float(other["wilson_low"])):
            out.append((key, v))
    return out


def tilt_limit_speed() -> float:
    """The steady speed (m/s) the plant's 12 deg tilt limit holds against drag: the pad speed
    a chase can match, the wind it can stand (the identified speed per radian of tilt, x
    axis, times the limit: 17.2 x 0.209 = 3.6 m/s)."""
    from mpc_landing.model import AR_DRONE
    from mpc_landing.world.plant import PlantConfig

    return AR_DRONE.speed_per_tilt * PlantConfig().tilt_max


def plot(rows: list[dict], docs: Path, controllers, seeds: int) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(SWEEPS), figsize=(4 * len(SWEEPS), 3.2), sharey=True)
    for ax, (key, (label, values)) in zip(axes, SWEEPS.items()):
        for c in controllers:
            rs = [r for r in rows if r["parameter"] == key and r["controller"] == c]
            x = [r["value"] for r in rs]
            p = [r["success"] / r["seeds"] for r in rs]
            err = [[max(pi - r["wilson_low"], 0.0) for pi, r in zip(p, rs)],
                   [max(r["wilson_high"] - pi, 0.0) for pi, r in zip(p, rs)]]
            ax.errorbar(x, p, yerr=err, marker="o", capsize=3, label=c,
                        ls=":" if c.endswith("oracle") else "-")
        ax.axhline(0.95, color="grey", lw=0.8, ls="--")
        if key in ("robot_speed", "wind_mean"):
            v = tilt_limit_speed()
            ax.axvline(v, color="black", lw=1.0, ls="-.")
            ax.text(v, 0.5, f" 12 deg tilt\n holds {v:.2f} m/s", fontsize=8, va="center",
                    ha="right")
        if key == "camera_latency":  # fixes older than the filter's history are refused
            h = EstimatorSettings().history
            ax.axvline(h, color="black", lw=1.0, ls="-.")
            ax.text(h, 0.5, f"filter history\n{h:.1f} s ", fontsize=8, va="center",
                    ha="right")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"success ({seeds} seeds, Wilson 95 %)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(docs / "edges.png", dpi=120)
    if "mpc" in controllers and "lqr-i" in controllers:
        late = behind(rows)
        print(f"mpc behind lqr-i at {len(late)} points"
              + (": " + ", ".join(f"{k} = {v:g}" for k, v in late) if late else ""))
    print(f"wrote {docs / 'edges.csv'} and {docs / 'edges.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
