"""The outcome of one landing, simulated or live (the one result type): time series,
transitions, touchdown, and its plot; a live trial adds its safety stops, latencies, command
periods and link figures (there is no truth in a live trial: the track is dead-reckoned from
navdata, :func:`dead_reckoned`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..onboard.sequencer import State


@dataclass(frozen=True, kw_only=True)
class LandingResult:
    """Time series, transitions and outcome of one landing (built by keyword)."""

    scenario: str  # the scenario's name
    scenario_values: dict  # every field of the scenario, as flown
    controller: str
    seed: int
    t: np.ndarray
    drone: np.ndarray  # (n, 3) world position
    pad: np.ndarray  # (n, 2)
    rel_est: np.ndarray  # (n, 2) estimated drone - pad
    tilt: np.ndarray  # (n, 2) pitch, roll commanded
    height: np.ndarray  # (n,) above the pad
    states: list  # (t, state, reason)
    success: bool
    centered: bool
    touchdown_error_m: float | None
    yaw_offset_deg: float | None
    duration_s: float
    failure: str | None
    tilt_max: float = math.radians(12.0)
    touchdown_speed_m_s: float | None = None  # horizontal, over the pad, at contact
    touchdown_sink_m_s: float | None = None  # vertical, down > 0
    touchdown_tilt_deg: float | None = None
    centering: str | None = None  # how DONE knew: "measured" (flap feedback) or "unverified"
    touchdown_xy_m: tuple[float, float] | None = None  # hull centre in the pad frame at contact
    # a live trial's (None / empty in a simulated landing)
    stops: tuple = ()  # (t, kind, detail): the safety stops that fired
    latencies_s: tuple = ()  # frame arrival -> the command after its fix was sent
    command_periods_s: tuple = ()  # between datagrams while the lander flew
    navdata_rate_hz: float | None = None  # pre-flight
    tracks: tuple[str, str] = ("pad (truth)", "drone (truth)")  # the top view's two labels
    frames: int | None = None  # decoded
    control_state: str | None = None  # the vehicle's state at the end

    @property
    def live(self) -> bool:
        return self.navdata_rate_hz is not None

    def summary(self) -> dict:
        return {"scenario": self.scenario, "controller": self.controller, "seed": self.seed,
                "scenario_values": self.scenario_values, "success": self.success, "centered": self.centered,
                "centering": self.centering,
                "touchdown_error_m": self.touchdown_error_m,
                "touchdown_xy_m": None if self.touchdown_xy_m is None else
                list(self.touchdown_xy_m),
                "touchdown_speed_m_s": self.touchdown_speed_m_s,
                "touchdown_sink_m_s": self.touchdown_sink_m_s,
                "touchdown_tilt_deg": self.touchdown_tilt_deg,
                "yaw_offset_deg": self.yaw_offset_deg, "duration_s": self.duration_s,
                "failure": self.failure,
                "events": [{"t": round(t, 3), "state": s, "reason": r}
                           for t, s, r in self.states], **(self._live() if self.live else {})}

    def _live(self) -> dict:
        def pct(v, q):
            return float(np.percentile(v, q)) if len(v) else None

        lat, per = self.latencies_s, self.command_periods_s
        return {"stops": [{"t": round(t, 3), "kind": k, "detail": d} for t, k, d in self.stops],
                "latency_median_s": pct(lat, 50), "latency_p99_s": pct(lat, 99),
                "latencies": len(lat), "command_period_median_s": pct(per, 50),
                "command_period_p1_s": pct(per, 1), "command_period_p99_s": pct(per, 99),
                "navdata_rate_hz": self.navdata_rate_hz, "frames": self.frames,
                "control_state": self.control_state}

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame({"t": self.t, "x": self.drone[:, 0], "y": self.drone[:, 1],
                             "z": self.drone[:, 2], "pad_x": self.pad[:, 0],
                             "pad_y": self.pad[:, 1], "rel_est_x": self.rel_est[:, 0],
                             "rel_est_y": self.rel_est[:, 1], "pitch_cmd": self.tilt[:, 0],
                             "roll_cmd": self.tilt[:, 1], "height": self.height})

    def plot(self, path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(2, 2, figsize=(11, 8))
        a = ax[0, 0]
        a.plot(self.pad[:, 0], self.pad[:, 1], "k-", label=self.tracks[0])
        a.plot(self.drone[:, 0], self.drone[:, 1], "-", color="C0", label=self.tracks[1])
        a.plot(*self.drone[0, :2], "o", color="C0", ms=5, label="take-off")
        a.plot(*self.drone[-1, :2], "x", color="C3", ms=8, label="end")
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel("x east (m)")
        a.set_ylabel("y north (m)")
        a.set_title("top view (world frame)")
        a.legend(fontsize=8, loc="best")
        a = ax[0, 1]
        a.plot(self.t, self.height)
        a.set_ylabel("height above the pad (m)")
        a = ax[1, 0]
        a.plot(self.t, np.degrees(self.tilt[:, 0]), lw=0.9, label="pitch command")
        a.plot(self.t, np.degrees(self.tilt[:, 1]), lw=0.9, label="roll command")
        lim = math.degrees(self.tilt_max)
        for sg in (1, -1):
            a.axhline(sg * lim, color="k", ls=":", lw=0.8,
                      label=f"tilt limit \u00b1{lim:.0f}\u00b0" if sg > 0 else None)
        a.set_ylim(-1.45 * lim, 1.45 * lim)  # (room above the limit for the legend)
        a.set_ylabel("tilt (deg)")
        a.legend(fontsize=8, loc="upper center", ncol=3, frameon=False)
        a = ax[1, 1]
        order = [s.value for s in State]
        ts = [e[0] for e in self.states] + [self.duration_s]
        for i, (t0, s, _) in enumerate(self.states):
            a.barh(order.index(s), ts[i + 1] - t0, left=t0)
        a.set_yticks(range(len(order)), order, fontsize=7)
        a.set_title("state timeline")
        for a in (ax[0, 1], ax[1, 0], ax[1, 1]):  # one time axis for the three time panels
            a.set_xlabel("t (s)")
            a.set_xlim(min([float(self.t[0])] + [e[0] for e in self.states[:1]]),
                       self.duration_s)
        fig.suptitle(f"{self.scenario} / {self.controller}: "
                     f"{'centered' if self.centered else self.failure or 'not centered'}")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)


def dead_reckoned(t, yaw, vbx, vby, altitude) -> np.ndarray:
    """The drone's track from navdata alone, ``(n, 3)`` m: the body velocity turned by the yaw
    and summed over the steps, the altitude as z (a live trial has no truth)."""
    t, yaw = np.asarray(t, float), np.asarray(yaw, float)
    dt = np.diff(t, prepend=t[0])
    c, s = np.cos(yaw), np.sin(yaw)
    vx, vy = c * np.asarray(vbx) - s * np.asarray(vby), s * np.asarray(vbx) + c * np.asarray(vby)
    return np.column_stack([np.cumsum(vx * dt), np.cumsum(vy * dt), np.asarray(altitude)])
