"""The reproduction's output: the figures and REPORT.md (:mod:`.reproduce` computes)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Entry:
    """One number: the thesis's value, ours, and the verdict."""

    name: str
    thesis: float | str | None
    ours: float | str | None
    unit: str
    match: bool | None
    note: str = ""

    def __post_init__(self):  # plain JSON types (numpy scalars sneak in otherwise)
        for name in ("thesis", "ours"):
            v = getattr(self, name)
            if isinstance(v, (np.floating, np.integer, int)) and not isinstance(v, bool):
                object.__setattr__(self, name, float(v))
        if self.match is not None:
            object.__setattr__(self, "match", bool(self.match))



def figures(out: Path, ident, lq_resp, fig17, adaptive, stc, delay, glitch, heliport
             ) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context({"figure.constrained_layout.use": True}):  # (laid out in the one draw
        return _figures(plt, out, ident, lq_resp, fig17, adaptive, stc, delay, glitch,  # the
                        heliport)  # PNG needs; tight_layout drew each figure twice)


def _figures(plt, out: Path, ident, lq_resp, fig17, adaptive, stc, delay, glitch, heliport
             ) -> list[tuple[str, str]]:
    figs = []

    def save(fig, name, caption):
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        figs.append((name, caption))

    def step_responses(responses, name, caption):
        """Position and pitch command of 1 m step responses, one line per controller."""
        fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        drawn = []
        for label, r in responses.items():
            same = next((k for k, q in drawn if len(q.y) == len(r.y)
                         and np.allclose(q.y, r.y) and np.allclose(q.u, r.u)), None)
            style = {} if same is None else {"ls": (0, (4, 3)), "lw": 2.2}  # (dashed on top)
            shown = label if same is None else f"{label} (the same response as {same})"
            ax[0].plot(r.t, r.y, label=shown, **style)
            ax[1].plot(r.t, r.u, label=shown, **style)
            drawn.append((label, r))
        ax[0].set_ylabel("position [mm]")
        ax[1].set_ylabel("pitch command [mdeg]")
        ax[1].set_xlabel("t [s]")
        ax[0].legend(fontsize=8)
        save(fig, name, caption)

    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].plot(ident["t"], ident["pitch"], ".", ms=2, label="measured")
    ax[0].plot(ident["t"], ident["pitch_sim"], label="identified model")
    ax[0].set_ylabel("pitch [mdeg]")
    ax[1].plot(ident["t"], ident["vel"], ".", ms=2, label="measured")
    ax[1].plot(ident["t"], ident["vel_sim"], label="identified model")
    ax[1].set_ylabel("velocity [mm/s]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend()
    save(fig, "fig15_identification.png", "Fig. 15: model validation on a pitch step")

    step_responses(lq_resp, "fig18_19_lq.png",
                   "Figs. 18-19: LQ (Table 1) vs the existing controller, 1 m step")
    step_responses(fig17, "fig17_takahashi.png",
                   "Fig. 17: Takahashi PID vs the existing controller")

    res, log = adaptive
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].plot(res.t, res.r, "--", label="w")
    ax[0].plot(res.t, res.y, label="y")
    ax[0].set_ylabel("output")
    ax[0].legend()
    ax[1].plot(log["k"], 10 * log["g"], label="10 g")
    ax[1].plot(log["k"], log["T0"], label="T0 [steps]")
    ax[1].set_xlabel("step")
    ax[1].legend()
    save(fig, "fig11_12_adaptive.png", "Figs. 11-12: Alg. 1 on plant (32)")

    res, _, tracks, true_b2 = stc
    fig, ax = plt.subplots(2, 1, figsize=(7, 5))
    ax[0].plot(res.t, res.r, "--", label="w")
    ax[0].plot(res.t, res.y, label="y")
    ax[0].set_xlabel("step")
    ax[0].legend()
    for lam, est in tracks.items():
        ax[1].plot(est[:, 4], label=f"b2 estimate, lambda = {lam}")
    ax[1].plot(true_b2, "k--", label="true b2")
    ax[1].set_ylim(0.0, 2.5 * true_b2.max())
    ax[1].set_xlabel("step")
    ax[1].legend(fontsize=8)
    save(fig, "fig13_14_stc.png", "Figs. 13-14: STC on plant (32); RLS with forgetting")

    _, margins, delays, rho = delay
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, r in rho.items():
        ax.plot(1e3 * delays, r, label=f"{name} (margin {1e3 * margins[name]:.0f} ms)")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("command delay [ms]")
    ax.set_ylabel("closed-loop spectral radius")
    ax.legend(fontsize=8)
    save(fig, "delay_study.png", "Sect. 6.2: stability against transport delay")

    g = glitch
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.axvspan(4.0, 7.0, color="0.9", label="bright (window)")
    ax.plot(g["t"], g["truth"], "k-", lw=1, label="truth")
    ax.plot(g["t"], g["raw"], ".", ms=3, label="thesis-style blob fixes")
    ax.plot(g["t"], g["strict"], "x", ms=3, label="pattern-fit fixes")
    ax.plot(g["t"], g["open"], "-", lw=1, label="Kalman, no gate")
    ax.plot(g["t"], g["gated"], "-", lw=1.5, label="Kalman, chi2 gate")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("pad - drone, x [m]")
    ax.legend(fontsize=7)
    save(fig, "fig27_lighting_glitch.png", "Fig. 27: a lighting step, raw fixes and the gated "
         "estimate")

    from ..heliport.mechanics import MechanicsParams
    from ..heliport.study import feet_to_pose

    ws, placements = heliport
    base = MechanicsParams().base
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.add_patch(plt.Rectangle((-base / 2, -base / 2), base, base, fill=False, color="b"))
    for r, style in zip(ws, ("b--", "m-", "m-", "m-")):
        h = r["side_mm"] / 2000
        ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], style, lw=1,
                label=f"{r['yaw_deg']} deg: {r['side_mm']:.0f} mm (thesis {r['thesis_mm']:.0f})")
    for p in placements:
        x0, y0, yaw0 = feet_to_pose(*p.before)
        x1, y1, _ = feet_to_pose(*p.after_sim)
        ax.annotate("", (x1, y1), (x0, y0), arrowprops=dict(arrowstyle="->", lw=0.6,
                                                            color="g" if p.success else "r"))
        ax.plot([x0, x0 + 0.03 * math.cos(yaw0)], [y0, y0 + 0.03 * math.sin(yaw0)], "k-",
                lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="upper right")
    save(fig, "fig25_working_space.png", "Fig. 25: simulated working space and the 32 "
         "placements of Tables 5-6 (hull centre before -> after)")
    return figs


def report(entries: list[Entry], figs, designs) -> str:
    def fmt(v):
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)

    lines = ["# Reproduction of Blaha (2012), recomputed by mpc_landing", "",
             "Every number the thesis prints, ours beside it. `match`: within the printed "
             "precision unless the note gives another tolerance; `—`: the thesis prints no "
             "number to compare.", "",
             "| quantity | thesis | ours | unit | difference | verdict | note |",
             "|---|---|---|---|---|---|---|"]
    for e in entries:
        diff = (f"{e.ours - e.thesis:+.4g}" if isinstance(e.ours, (int, float))
                and isinstance(e.thesis, (int, float)) else "—")
        verdict = {True: "match", False: "**differs**", None: "—"}[e.match]
        lines.append(f"| {e.name} | {fmt(e.thesis)} | {fmt(e.ours)} | {e.unit} | {diff} | "
                     f"{verdict} | {e.note} |")
    n_match = sum(e.match is True for e in entries)
    n_diff = sum(e.match is False for e in entries)
    lines += ["", f"{n_match} match, {n_diff} differ, "
              f"{sum(e.match is None for e in entries)} without a thesis number to compare.",
              "", "## Figures", ""]
    for name, caption in figs:
        lines += [f"### {caption}", "", f"![{caption}]({name})", ""]
    lines += ["## Designs used in the figures (navdata units)", "",
              "| design | K1 [mdeg/mm] | K2 [mdeg/(mm/s)] | K3 [-] |", "|---|---|---|---|"]
    for name, g in designs.items():
        lines.append(f"| {name} | {g.K1:.4g} | {g.K2:.4g} | {g.K3:.4g} |")
    return "\n".join(lines) + "\n"
