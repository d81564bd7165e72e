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


def groups(df, swept, mode: str = "grid") -> list[tuple[str, object]]:
    """The comparisons: one per point of a grid's sweeps (a scenario, a latency), labelled
    ``key = value, ...`` (``all trials`` without sweeps); a random sample is one comparison of
    every sampled point (paired by point and seed)."""
    if mode != "grid" or not swept:
        return [("all trials", df)]
    out = []
    for vals, g in df.groupby(swept, sort=False):
        vals = vals if isinstance(vals, tuple) else (vals,)
        out.append((", ".join(_value(v) if k == "scenario" else f"{k} = {_value(v)}"
                              for k, v in zip(swept, vals)), g))
    return out


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


ALPHA = 0.05  # the summary's significance level (McNemar, the bootstrap's 95 % interval)


def summarise(df, swept, rng, mode: str = "grid", comps=None) -> list[dict]:
    """Per comparison (``comps``: :func:`groups`' list, made here if not given): the best
    controller (the highest success, then the lowest median error), the others against it on
    paired trials, and the failure modes of each."""
    out = []
    for label, g in comps if comps is not None else groups(df, swept, mode):
        ctls = list(dict.fromkeys(g["controller"]))
        per = {}
        for c in ctls:
            h = g[g["controller"] == c]
            ok, n = int(h["success"].sum()), len(h)
            per[c] = {"controller": c, "success": ok, "trials": n,
                      "wilson95": wilson_interval(ok, n),
                      "error_median_m": _pct(h.loc[h["success"], "touchdown_error_m"], 50),
                      "failures": count_failures(h.loc[~h["success"], "failure"])}
        best = max(ctls, key=lambda c: (per[c]["success"] / max(per[c]["trials"], 1),
                                        -(per[c]["error_median_m"] or math.inf)))
        others = []
        for c in ctls:
            if c == best:
                continue
            p = paired(g, best, c, swept, rng)  # (a = best: error best - c)
            ci = p.get("error_median_diff_ci95_m")
            if p["mcnemar_p"] < ALPHA:
                verdict = "lands less often" if p["only_a_landed"] > p["only_b_landed"] \
                    else "lands more often"
            elif ci is not None and ci[0] > 0:
                verdict = "lands closer"  # (c's error is below the best's)
            elif ci is not None and ci[1] < 0:
                verdict = "lands farther"
            else:
                verdict = "not distinguishable"
            others.append({**per[c], "verdict": verdict, "pair": p})
        out.append({"comparison": label, "best": per[best], "others": others,
                    "pairs": [paired(g, a, b, swept, rng) for i, a in enumerate(ctls)
                              for b in ctls[i + 1:]]})
    return out


def _rate(r) -> str:
    lo, hi = r["wilson95"]
    return f"{r['success']}/{r['trials']} ({100 * lo:.1f}-{100 * hi:.1f} %)"


def _err(r) -> str:
    e = r["error_median_m"]
    return "no landing" if e is None else f"median error {1000 * e:.0f} mm"


def _modes(r, top: int = 2) -> str:
    items = list(r["failures"].items())[:top]
    more = len(r["failures"]) - len(items)
    return "; ".join(f"{n} × \u201c{why}\u201d" for why, n in items) + \
        (f" and {more} other kind{'s' * (more > 1)}" if more > 0 else "")


def summary_lines(summary) -> list[tuple[int, str]]:
    """The summary as (depth, sentence): per comparison its best, then each verdict, then
    (depth 2) each controller behind on success with its failure modes."""
    lines = []
    for s in summary:
        b = s["best"]
        lines.append((0, f"{s['comparison']}: best {b['controller']}, {_rate(b)} landed, "
                         f"{_err(b)}."))
        by = {}
        for o in s["others"]:
            by.setdefault(o["verdict"], []).append(o)
        if by.get("not distinguishable"):
            lines.append((1, "Not distinguishable from it: " + ", ".join(
                f"{o['controller']} ({_rate(o)}, McNemar p = {o['pair']['mcnemar_p']:.2g}"
                + (f", error {_diff(o)}" if "error_median_diff_m" in o["pair"] else "")
                + ")" for o in by["not distinguishable"]) + "."))
        for v in ("lands closer", "lands farther"):
            if by.get(v):
                lines.append((1, f"As often, but {v} than {b['controller']} (its median "
                                 f"error minus {b['controller']}'s): " + ", ".join(
                                     f"{o['controller']} {_diff(o)}" for o in by[v]) + "."))
        for v in ("lands more often", "lands less often"):
            if by.get(v):
                lines.append((1, f"{v.capitalize()} than {b['controller']}:"))
                lines += [(2, f"{o['controller']} {_rate(o)}, McNemar p = "
                              f"{o['pair']['mcnemar_p']:.2g}"
                              + (f"; fails by {_modes(o)}" if o["failures"] else "") + ".")
                          for o in by[v]]
    return lines


def _diff(o) -> str:
    """The other's median error minus the best's, with the bootstrap interval (mm)."""
    p = o["pair"]
    d, (lo, hi) = -p["error_median_diff_m"], p["error_median_diff_ci95_m"]
    return f"{1000 * d:+.1f} mm ({1000 * -hi:+.1f} .. {1000 * -lo:+.1f}, {p['both_landed']} " \
        "pairs)"


def _fig_to_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _categorical(v) -> bool:
    return not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)


def figures(df, swept, mode: str = "grid", comps=None) -> dict[str, tuple[bytes, str]]:
    """The report's figures: name -> (PNG, caption); ``comps`` as for :func:`summarise`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..heliport.workspace import WORKSPACE_HALF

    ctls = list(dict.fromkeys(df["controller"]))
    colour = {c: f"C{i % 10}" for i, c in enumerate(ctls)}
    figs = {}
    for key in swept:
        values = sorted(df[key].dropna().unique(), key=lambda v: (str(type(v)), v))
        cat = _categorical(values) or len(values) <= 3
        fig, ax = plt.subplots(figsize=(max(5.5, 1.1 * len(values) * (1 + len(ctls) / 6)), 3.6))
        width = 0.8
        for i, c in enumerate(ctls):
            g = df[df["controller"] == c]
            xs, p, lo, hi = [], [], [], []
            for j, v in enumerate(values):
                h = g[g[key] == v]
                if not len(h):
                    continue
                ok, n = int(h["success"].sum()), len(h)
                w = wilson_interval(ok, n)
                x = j if cat else float(v)
                if cat:  # controllers side by side within a category
                    x += (i - (len(ctls) - 1) / 2) * width / max(len(ctls), 1)
                xs.append(x)
                p.append(100 * ok / n)
                lo.append(max(0.0, 100 * (ok / n - w[0])))  # (>= 0 despite rounding)
                hi.append(max(0.0, 100 * (w[1] - ok / n)))
            ax.errorbar(xs, p, yerr=[lo, hi], fmt="o" if cat else "o-", color=colour[c],
                        ms=5, capsize=3, lw=1.2, label=c)
        if cat:
            ax.set_xticks(range(len(values)), [_value(v) for v in values])
            for j in range(1, len(values)):
                ax.axvline(j - 0.5, color="0.85", lw=0.8)
        ax.set_xlabel(key)
        ax.set_ylabel("landed % (Wilson 95 %)")
        ax.set_ylim(-4, 104)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        side = " Controllers side by side within each value." if cat else ""
        figs[f"success_by_{key}.png"] = (
            _fig_to_png(fig), f"Landed share per controller and {key}, with the Wilson 95 % "
            f"interval of each (its bar).{side}")
        plt.close(fig)
    comps = (comps if comps is not None else groups(df, swept, mode))[:8]
    ncol = min(4, len(comps))
    nrow = math.ceil(len(comps) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.5 * nrow + 0.6), squeeze=False,
                             sharex=True, sharey=True)
    for ax, (label, g) in zip(axes.flat, comps):
        for j, (yaw, half) in enumerate(WORKSPACE_HALF):  # the working space by touchdown yaw
            ax.add_patch(plt.Rectangle((-half, -half), 2 * half, 2 * half, fill=False,
                                       lw=0.9, ls=("-", "--", "-.", ":")[j % 4], color="k"))
        for c in ctls:
            h = g[g["controller"] == c].dropna(subset=["touchdown_x_m"])
            for ok, mk in ((True, "o"), (False, "x")):
                k = h[h["success"] == ok]
                ax.scatter(k["touchdown_x_m"], k["touchdown_y_m"], s=10, marker=mk,
                           color=colour[c], alpha=0.6, lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x in the pad frame (m)")
        ax.set_ylabel("y (m)")
    for ax in list(axes.flat)[len(comps):]:
        ax.set_visible(False)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="s", color=colour[c], label=c) for c in ctls] + [
        Line2D([], [], ls="", marker="o", color="0.3", label="landed"),
        Line2D([], [], ls="", marker="x", color="0.3", label="failed")] + [
        Line2D([], [], ls=("-", "--", "-.", ":")[j % 4], color="k",
               label=f"working space, yaw ≤ {yaw:.0f}°") for j, (yaw, _) in
        enumerate(WORKSPACE_HALF)]
    fig.legend(handles=handles, loc="lower center", ncol=min(6, len(handles)), fontsize=7,
               frameon=False, bbox_to_anchor=(0.5, -0.02 - 0.03 * (len(handles) > 6)))
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    figs["touchdown_points.png"] = (
        _fig_to_png(fig), "Where each trial touched down, in the pad's frame, one panel per "
        "comparison: dots landed, crosses failed; the squares are the working space the flaps "
        "centre from (thesis Table 2), by the touchdown's yaw.")
    plt.close(fig)
    fig, axes = plt.subplots(1, len(comps), figsize=(max(4.0, 0.5 * len(ctls)) * len(comps)
                                                     + 0.5, 3.4), squeeze=False, sharey=True)
    for ax, (label, g) in zip(axes[0], comps):
        data = [1000 * g.loc[(g["controller"] == c) & g["success"],
                             "touchdown_error_m"].dropna().to_numpy(float) for c in ctls]
        pos = [i for i, d in enumerate(data) if len(d)]
        if pos:
            bp = ax.boxplot([data[i] for i in pos], positions=pos, widths=0.6,
                            whis=(5, 95), showfliers=True, patch_artist=True)
            for i, box in zip(pos, bp["boxes"]):
                box.set_facecolor(colour[ctls[i]])
                box.set_alpha(0.5)
        for i, d in enumerate(data):
            if not len(d):
                ax.text(i, 0.5, "none\nlanded", ha="center", va="bottom", fontsize=7,
                        color="0.4", transform=ax.get_xaxis_transform())
        ax.set_xticks(range(len(ctls)), ctls, rotation=45, ha="right", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("touchdown error of the landings (mm)")
    figs["touchdown_error.png"] = (
        _fig_to_png(fig), "The touchdown error (distance from the pad's centre) of the trials "
        "that landed: box the quartiles, whiskers the 5th and 95th percentiles, points beyond.")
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


def planned(config: dict, version: str) -> dict[int, int]:
    """Trials the study plans per cell (for the code ``version``); {} if its config no longer
    parses here (a ledger of other code: then no completeness check)."""
    from .config import StudyError, parse

    try:
        study = parse(config, "the ledger's study")
    except StudyError:
        return {}
    out: dict[int, int] = {}
    for t in study.trials(version):
        out[t.cell] = out.get(t.cell, 0) + 1
    return out


SIGN = ("error A−B is the median over paired landings of A's touchdown error minus B's: "
        "negative means A lands closer to the pad's centre")


def write(db, out: str | Path) -> dict:
    """Write the report into ``out``; returns its paths and the tables."""
    df, meta, config, swept = trials_frame(db)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mode = (config.get("study") or {}).get("mode", "grid")
    cells = cell_table(df, swept)
    rng = np.random.default_rng(0)
    comps = groups(df, swept, mode)
    summary = summarise(df, swept, rng, mode, comps)
    pairs = [p for s in summary for p in s["pairs"]]
    figs = figures(df, swept, mode, comps)
    for name, (png, _) in figs.items():
        (out / name).write_bytes(png)
    df.to_parquet(out / "trials.parquet", index=False)
    last = _json_or_empty(meta.get("last_run"))
    plan = planned(config, meta.get("code_version", ""))
    done = df.groupby("cell").size().to_dict()
    short = {c: (int(done.get(c, 0)), n) for c, n in sorted(plan.items())
             if done.get(c, 0) < n}
    info = {"study": meta["name"], "trials": len(df), "planned": sum(plan.values()) or None,
            "complete": not short, "code_version": meta.get("code_version", "-"),
            "machine": f"{platform.node()} {platform.machine()}",
            "python": platform.python_version(),
            "trial_seconds_total": float(df["seconds"].sum()), "config": config,
            "last_run": last}
    description = str((config.get("study") or {}).get("description", "")).strip()
    warning = ""
    if short:
        warning = (f"Incomplete: {len(df)} of {info['planned']} planned trials are in the "
                   f"ledger ({len(short)} of {len(plan)} cells short, e.g. cell "
                   + ", ".join(f"{c}: {d}/{n}" for c, (d, n) in list(short.items())[:4])
                   + "). The figures below are of the finished trials only; `study run` "
                   "resumes the rest.")
    run = (f"{len(df)} trials; their own run times add up to "
           f"{info['trial_seconds_total']:.0f} s of worker time")
    if last.get("seconds") is not None:
        run += (f"; the last run took {last['seconds']:.0f} s of wall time for "
                f"{last.get('ran', '?')} trials on {last.get('workers', '?')} workers "
                f"({last.get('backend', '?')})")
    run += (f". Machine {info['machine']}, Python {info['python']}, code version "
            f"{info['code_version']} (the package's source hash: the report shows that "
            f"version's trials only).")
    head = (["controller"] + ["success (Wilson 95 %)", "error mm med / p95 / max",
                              "yaw p95 deg", "time to land s (median)", "failures"])
    by_comp = {label: [c for c in cells if c["cell"] in set(g["cell"])] for label, g in comps}
    pref = None if mode == "grid" else swept

    def cell_row(c):
        lo, hi = c["wilson95"]
        vals = [f"{c[k]:g}" if isinstance(c[k], float) else str(c[k]) for k in swept] \
            if pref else []
        return [c["controller"], *vals,
                f"{c['success']}/{c['trials']} ({100 * lo:.1f}-{100 * hi:.1f} %)",
                f"{_fmt(c['error_median_m'], 1000)} / {_fmt(c['error_p95_m'], 1000)} / "
                f"{_fmt(c['error_max_m'], 1000)}", _fmt(c["yaw_p95_deg"], 1, 1),
                _fmt(c["time_median_s"], 1, 1),
                [f"{n} × {why}" for why, n in c["failures"].items()] or "none"]

    if pref:
        head = head[:1] + swept + head[1:]
    phead = ["A", "B", "paired trials", "only A landed", "only B landed", "McNemar p",
             "error A−B mm, median (bootstrap 95 %)"]

    def pair_row(p):
        return [p["a"], p["b"], str(p["pairs"]), str(p["only_a_landed"]),
                str(p["only_b_landed"]), f"{p['mcnemar_p']:.3g}",
                "- (fewer than 5 paired landings)" if "error_median_diff_m" not in p else
                f"{1000 * p['error_median_diff_m']:+.1f} "
                f"({1000 * p['error_median_diff_ci95_m'][0]:+.1f} .. "
                f"{1000 * p['error_median_diff_ci95_m'][1]:+.1f})"]

    lines = summary_lines(summary)
    captions = {n: cap for n, (_, cap) in figs.items()}

    def md_cell(x):
        return "<br>".join(map(md_text, x)) if isinstance(x, list) else md_text(x)

    def md_table(h, rs):
        return "\n".join(["| " + " | ".join(map(md_text, h)) + " |", "|" + "---|" * len(h)] +
                          ["| " + " | ".join(map(md_cell, r)) + " |" for r in rs])

    md = [f"# Study {md_text(meta['name'])}", ""]
    if description:
        md += [md_text(description), ""]
    if warning:
        md += [f"> **{md_text(warning)}**", ""]
    md += ["## Summary", "", "Per comparison, the best controller (the highest success, then "
           "the lowest median error) and the others against it on the same seeds: McNemar's "
           f"exact test on success and a paired bootstrap of the error, at {ALPHA:g}.", ""]
    md += ["  " * depth + "- " + md_text(ln) for depth, ln in lines]
    md += ["", "## Cells", ""]
    for label, cs in by_comp.items():
        md += [f"### {md_text(label)}", "", md_table(head, [cell_row(c) for c in cs]), ""]
    md += ["## Paired comparisons (same cell values, same seeds)", "", md_text(SIGN) + ".", ""]
    for s in summary:
        md += [f"### {md_text(s['comparison'])}", "",
               md_table(phead, [pair_row(p) for p in s["pairs"]]) if s["pairs"] else
               "(one controller)", ""]
    md += ["## Figures", ""]
    md += [f"![{md_text(captions[n])}]({n})\n\n*{md_text(captions[n])}*\n" for n in figs]
    md += ["## Run", "", md_text(run), "", "## Config", "", "```json",
           json.dumps(config, indent=1), "```"]
    (out / "report.md").write_text("\n".join(md) + "\n")

    def html_cell(x):
        if isinstance(x, list):
            return "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in x) + "</ul>"
        return html.escape(x)

    def html_table(h, rs):
        return ("<table><tr>" + "".join(f"<th>{html.escape(x)}</th>" for x in h) + "</tr>" +
                "".join("<tr>" + "".join(f"<td>{html_cell(x)}</td>" for x in r) + "</tr>"
                        for r in rs) + "</table>")

    def html_summary():
        out, depth = [], -1
        for d, ln in lines:
            if d > depth:
                out.append("<ul class='summary'>" * (d - depth))
            else:
                out.append("</li>" + "</ul></li>" * (depth - d))
            depth = d
            head, sep, rest = ln.partition(":")
            out.append(f"<li><b>{html.escape(head)}</b>{sep}{html.escape(rest)}" if d == 0
                       else f"<li>{html.escape(ln)}")
        out.append("</li>" + "</ul></li>" * depth + "</ul>" if lines else "")
        return "".join(out)

    imgs = "".join(f'<figure><img src="data:image/png;base64,'
                   f'{base64.b64encode(png).decode()}" alt="{html.escape(cap)}">'
                   f"<figcaption>{html.escape(cap)}</figcaption></figure>"
                   for n, (png, cap) in figs.items())
    cells_html = "".join(f"<h3>{html.escape(label)}</h3>"
                         f"{html_table(head, [cell_row(c) for c in cs])}"
                         for label, cs in by_comp.items())
    pairs_html = "".join(f"<h3>{html.escape(s['comparison'])}</h3>"
                         + (html_table(phead, [pair_row(p) for p in s["pairs"]])
                            if s["pairs"] else "<p>(one controller)</p>") for s in summary)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>Study "
            f"{html.escape(meta['name'])}</title><style>body{{font-family:sans-serif;"
            f"margin:2em;max-width:75em}} table{{border-collapse:collapse;margin-bottom:1em}}"
            f" td,th{{border:1px solid #999;padding:3px 6px;font-size:13px;vertical-align:top}}"
            f" td ul{{margin:0;padding-left:1.1em}} figure{{display:inline-block;"
            f"vertical-align:top;max-width:100%}} figure img{{max-width:100%}} figcaption{{"
            f"font-size:13px;max-width:40em}} .warn{{background:#fff3cd;border:1px solid "
            f"#e0b000;padding:.6em}} .summary li{{margin:.25em 0}}</style></head><body>"
            f"<h1>Study {html.escape(meta['name'])}</h1>"
            + (f"<p>{html.escape(description)}</p>" if description else "")
            + (f"<p class='warn'><b>{html.escape(warning)}</b></p>" if warning else "")
            + f"<h2>Summary</h2><p>Per comparison, the best controller (the highest success, "
            f"then the lowest median error) and the others against it on the same seeds: "
            f"McNemar's exact test on success and a paired bootstrap of the error, at "
            f"{ALPHA:g}.</p>{html_summary()}<h2>Figures</h2>{imgs}<h2>Cells</h2>{cells_html}"
            f"<h2>Paired comparisons (same cell values, same seeds)</h2><p>"
            f"{html.escape(SIGN)}.</p>{pairs_html}<h2>Run</h2><p>{html.escape(run)}</p>"
            f"<h2>Config</h2><pre>{html.escape(json.dumps(config, indent=1))}</pre>"
            f"</body></html>")
    (out / "index.html").write_text(page)
    return {"out": str(out), "cells": cells, "pairs": pairs, "summary": summary,
            "summary_text": lines, "meta": info, "warning": warning}
