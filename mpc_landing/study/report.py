"""The study's offline report: ``index.html`` (self-contained), ``report.md``, the figures
and ``trials.parquet``, from the ledger alone.

Per cell: success with its Wilson 95 % interval, the touchdown error (median, p95, max) and yaw
p95 of the successes, their median time to land, the failures counted by reason.  Per swept
key: success against the value with interval bands, per controller.  The touchdown points over
the working space (Table 2, by yaw).  Controllers compared on paired seeds (the same cell
values and seed): McNemar's exact test on success, a paired bootstrap of the touchdown error
where both landed.  The run's metadata.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import platform
from pathlib import Path

import numpy as np

from ..stats import count_failures, wilson_interval
from .ledger import Ledger, config_of


def trials_frame(db):
    """One row per finished trial (pandas), the cell's swept values as columns."""
    import pandas as pd

    led = Ledger(db)
    try:
        meta = led.meta()
        if not meta:
            raise ValueError(f"{db}: an empty ledger (no study has run into it)")
        config = config_of(db, meta)
        sweep = config.get("sweep", [])
        if not isinstance(sweep, list) or not all(isinstance(sw, dict) and "key" in sw
                                                  for sw in sweep):
            raise ValueError(f"DB: {db}: its study config's sweep is damaged")
        swept = [sw["key"] for sw in sweep]
        rows = []
        for r in led.rows(meta.get("code_version")):  # the trials of the last run's code
            s = r["summary"] or {}
            vals = s.get("scenario_values", {})
            xy = s.get("touchdown_xy_m") or (None, None)
            rows.append({"id": r["id"], "cell": r["cell"], "controller": r["controller"],
                         "seed": r["seed"], "outcome": r["outcome"],
                         "success": bool(r["success"]) if r["success"] is not None else False,
                         "touchdown_error_m": s.get("touchdown_error_m"),
                         "touchdown_x_m": xy[0], "touchdown_y_m": xy[1],
                         "yaw_offset_deg": s.get("yaw_offset_deg"),
                         "duration_s": s.get("duration_s"),
                         "touchdown_speed_m_s": s.get("touchdown_speed_m_s"),
                         "touchdown_sink_m_s": s.get("touchdown_sink_m_s"),
                         "failure": s.get("failure") if r["outcome"] != "crashed" else
                         "crashed: " + ((r["traceback"] or "").strip().splitlines()
                                        or ["(no traceback)"])[-1],
                         "centering": s.get("centering"), "seconds": r["seconds"],
                         **{k: vals.get("name" if k == "scenario" else k) for k in swept}})
        return pd.DataFrame(rows), meta, config, swept
    finally:
        led.close()


def _pct(v, q):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.percentile(v, q)) if v else None


def cell_table(df, swept) -> list[dict]:
    out = []
    for (cell, ctl), g in df.groupby(["cell", "controller"], sort=True):
        ok = int(g["success"].sum())
        n = len(g)
        lo, hi = wilson_interval(ok, n)
        won = g[g["success"]]
        out.append({"cell": int(cell), "controller": ctl,
                    **{k: g[k].iloc[0] for k in swept},
                    "success": ok, "trials": n, "wilson95": (lo, hi),
                    "error_median_m": _pct(won["touchdown_error_m"], 50),
                    "error_p95_m": _pct(won["touchdown_error_m"], 95),
                    "error_max_m": _pct(won["touchdown_error_m"], 100),
                    "yaw_p95_deg": _pct(won["yaw_offset_deg"].abs(), 95),
                    "time_median_s": _pct(won["duration_s"], 50),
                    "touchdown_speed_p95_m_s": _pct(won["touchdown_speed_m_s"], 95),
                    "touchdown_sink_p95_m_s": _pct(won["touchdown_sink_m_s"], 95),
                    "failures": count_failures(g.loc[~g["success"], "failure"])})
    return out


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs ``b`` and ``c``."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def paired(df, a: str, b: str, swept, rng, n_boot: int = 2000) -> dict:
    """Controllers ``a`` and ``b`` on the same cell values and seeds."""
    key = swept + ["seed"]
    A = df[df["controller"] == a].set_index(key)
    B = df[df["controller"] == b].set_index(key)
    common = A.index.intersection(B.index)
    sa, sb = A.loc[common, "success"].to_numpy(), B.loc[common, "success"].to_numpy()
    only_a, only_b = int((sa & ~sb).sum()), int((~sa & sb).sum())
    both = common[(sa & sb)]
    ea = A.loc[both, "touchdown_error_m"].to_numpy(float)
    eb = B.loc[both, "touchdown_error_m"].to_numpy(float)
    out = {"a": a, "b": b, "pairs": len(common), "only_a_landed": only_a,
           "only_b_landed": only_b, "mcnemar_p": mcnemar_exact(only_a, only_b),
           "both_landed": len(both)}
    if len(both) >= 5:
        d = ea - eb
        idx = rng.integers(0, len(d), (n_boot, len(d)))
        med = np.median(d[idx], axis=1)
        out.update(error_median_diff_m=float(np.median(d)),
                   error_median_diff_ci95_m=[float(np.percentile(med, 2.5)),
                                             float(np.percentile(med, 97.5))])
    return out


def _fig_to_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def figures(df, swept) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..heliport.workspace import WORKSPACE_HALF

    figs = {}
    for key in swept:
        fig, ax = plt.subplots(figsize=(5.5, 3.4))
        for ctl, g in df.groupby("controller"):
            pts = []
            for v, h in g.groupby(key):
                ok, n = int(h["success"].sum()), len(h)
                lo, hi = wilson_interval(ok, n)
                pts.append((v, ok / n, lo, hi))
            v, p, lo, hi = map(np.array, zip(*sorted(pts)))
            x = v.astype(float) if v.dtype.kind in "fi" else np.arange(len(v))
            ax.plot(x, 100 * p, "o-", label=ctl)
            ax.fill_between(x, 100 * lo, 100 * hi, alpha=0.2)
            if v.dtype.kind not in "fi":
                ax.set_xticks(x, v)
        ax.set_xlabel(key)
        ax.set_ylabel("success %")
        ax.set_ylim(0, 101)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        figs[f"success_vs_{key}.png"] = _fig_to_png(fig)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    for j, (yaw, half) in enumerate(WORKSPACE_HALF):  # the working space by touchdown yaw
        ax.add_patch(plt.Rectangle((-half, -half), 2 * half, 2 * half, fill=False,
                                   lw=1.2, ls=("-", "--", "-.", ":")[j % 4], color="k",
                                   label=f"working space up to {yaw:.0f} deg of yaw"))
    for i, (ctl, g) in enumerate(df.groupby("controller")):
        g = g.dropna(subset=["touchdown_x_m"])
        for ok, mk in ((True, "o"), (False, "x")):
            h = g[g["success"] == ok]
            ax.scatter(h["touchdown_x_m"], h["touchdown_y_m"], s=8, marker=mk, color=f"C{i}",
                       alpha=0.6, label=f"{ctl} ({'landed' if ok else 'failed'})")
    ax.set_aspect("equal")
    ax.set_xlabel("x in the pad frame (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    figs["touchdown_points.png"] = _fig_to_png(fig)
    plt.close(fig)
    return figs


def _fmt(v, scale=1.0, digits=0):
    return "-" if v is None else f"{scale * v:.{digits}f}"


def md_text(text) -> str:
    """``text`` for a Markdown cell or heading: HTML's specials escaped (no ``<script>``), a
    ``|`` escaped, a newline or any other control character a space (a table stays a table)."""
    s = html.escape(str(text), quote=False).replace("|", "\\|")
    return "".join(ch if ch.isprintable() else " " for ch in s)


def _json_or_empty(text) -> dict:
    try:
        value = json.loads(text) if text else {}
    except (json.JSONDecodeError, TypeError):
        return {}
    return value if isinstance(value, dict) else {}


def write(db, out: str | Path) -> dict:
    """Write the report into ``out``; returns its paths and the tables."""
    df, meta, config, swept = trials_frame(db)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cells = cell_table(df, swept)
    ctls = list(dict.fromkeys(df["controller"]))
    rng = np.random.default_rng(0)
    pairs = [paired(df, a, b, swept, rng) for i, a in enumerate(ctls) for b in ctls[i + 1:]]
    figs = figures(df, swept)
    for name, png in figs.items():
        (out / name).write_bytes(png)
    df.to_parquet(out / "trials.parquet", index=False)
    info = {"study": meta["name"], "trials": len(df),
            "code_version": meta.get("code_version", "-"),
            "machine": f"{platform.node()} {platform.machine()}",
            "python": platform.python_version(),
            "trial_seconds_total": float(df["seconds"].sum()), "config": config,
            "last_run": _json_or_empty(meta.get("last_run"))}
    head = (["cell", "controller"] + swept +
            ["success (Wilson 95 %)", "error mm med / p95 / max", "yaw p95 deg", "time s",
             "failures"])
    rows = []
    for c in cells:
        lo, hi = c["wilson95"]
        rows.append([str(c["cell"]), c["controller"],
                     *[f"{c[k]:g}" if isinstance(c[k], float) else str(c[k]) for k in swept],
                     f"{c['success']}/{c['trials']} ({100 * lo:.1f}-{100 * hi:.1f} %)",
                     f"{_fmt(c['error_median_m'], 1000)} / {_fmt(c['error_p95_m'], 1000)} / "
                     f"{_fmt(c['error_max_m'], 1000)}", _fmt(c["yaw_p95_deg"], 1, 1),
                     _fmt(c["time_median_s"], 1, 1),
                     "; ".join(f"{n} {why}" for why, n in c["failures"].items()) or "none"])
    prow = [[p["a"], p["b"], str(p["pairs"]), str(p["only_a_landed"]), str(p["only_b_landed"]),
             f"{p['mcnemar_p']:.3g}",
             "-" if "error_median_diff_m" not in p else
             f"{1000 * p['error_median_diff_m']:+.1f} ({1000 * p['error_median_diff_ci95_m'][0]:+.1f}"
             f" .. {1000 * p['error_median_diff_ci95_m'][1]:+.1f})"] for p in pairs]
    phead = ["A", "B", "paired trials", "only A landed", "only B landed", "McNemar p",
             "error A-B mm, median (bootstrap 95 %)"]

    def md_table(h, rs):
        return "\n".join(["| " + " | ".join(map(md_text, h)) + " |", "|" + "---|" * len(h)] +
                         ["| " + " | ".join(map(md_text, r)) + " |" for r in rs])

    md = [f"# Study {md_text(meta['name'])}", "",
          f"{len(df)} trials; trial time {info['trial_seconds_total']:.0f} s on "
          f"{info['machine']} (Python {info['python']}); code version "
          f"{info['code_version']} (the package's source hash, of the last run); the last "
          f"run: {json.dumps(info['last_run'])}.", "",
          "## Cells", "",
          md_table(head, rows), "", "## Paired comparison (same cell values, same seeds)", "",
          md_table(phead, prow) if prow else "(one controller)", "", "## Figures", ""]
    md += [f"![{n}]({n})" for n in figs]
    md += ["", "## Config", "", "```json", json.dumps(config, indent=1), "```"]
    (out / "report.md").write_text("\n".join(md) + "\n")

    def html_table(h, rs):
        return ("<table><tr>" + "".join(f"<th>{html.escape(x)}</th>" for x in h) + "</tr>" +
                "".join("<tr>" + "".join(f"<td>{html.escape(x)}</td>" for x in r) + "</tr>"
                        for r in rs) + "</table>")

    imgs = "".join(f'<figure><img src="data:image/png;base64,'
                   f'{base64.b64encode(png).decode()}" alt="{html.escape(n)}">'
                   f"<figcaption>{html.escape(n)}</figcaption></figure>"
                   for n, png in figs.items())
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>Study "
            f"{html.escape(meta['name'])}</title><style>body{{font-family:sans-serif;"
            f"margin:2em}} table{{border-collapse:collapse}} td,th{{border:1px solid #999;"
            f"padding:3px 6px;font-size:13px}} figure{{display:inline-block}}</style></head>"
            f"<body><h1>Study {html.escape(meta['name'])}</h1><p>{len(df)} trials; trial "
            f"time {info['trial_seconds_total']:.0f} s on {html.escape(info['machine'])} "
            f"(Python {info['python']}).</p><h2>Cells</h2>{html_table(head, rows)}"
            f"<h2>Paired comparison</h2>"
            f"{html_table(phead, prow) if prow else '<p>(one controller)</p>'}"
            f"<h2>Figures</h2>{imgs}<h2>Config</h2><pre>"
            f"{html.escape(json.dumps(config, indent=1))}</pre></body></html>")
    (out / "index.html").write_text(page)
    return {"out": str(out), "cells": cells, "pairs": pairs, "meta": info}
