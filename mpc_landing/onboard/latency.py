"""The camera's unmodelled latency, found from the fixes themselves.

A fix is cast onto the pad's plane with the drone's attitude, height and position at its
frame's time, which a live link takes as the frame's arrival less a configured latency.  Where
the real latency is longer (a video pipeline's encoding and decoding, a loaded machine), each
fix is cast with the attitude of a later instant: at 1.5 m, a tilt that moved 0.1 rad in the
missing 0.2 s puts the pad 0.15 m off.  The simulated S0, a standing pad in calm air, landed
100/100 with the latency exact, 79/100 with 0.2 s unmodelled and 0/100 with 0.4 s
(``benchmarks/latency_mismatch.py``).

For each candidate extra latency ``c`` the fix is cast at ``t - c`` and the drone's
dead-reckoned position then is added: the pad's implied world position.  With the right ``c``
that track is the pad's own, smooth (a pad stands or drives at a nearly constant velocity); a
wrong one carries the drone's tilt changes.  A candidate's residual is its newest point's
distance from the straight line fitted to its last ``window`` points; the residuals are
compared in pairs with the chosen candidate's (the same fix: the pixel's noise is common), and
the choice moves, to the candidate with the least mean squared residual, only when one's is
below the chosen one's by ``sigmas`` standard errors over at least ``warmup`` fixes (forgotten
at ``forget`` a fix: a latency that changes is followed).  Until the choice has stood for
``warmup`` fixes, each fix's covariance is widened by the candidates' spread (:meth:`spread`):
the first fixes of a latency not yet found, cast while the drone tilts, no longer pull the
estimate along with the tilt.
"""

from __future__ import annotations

import math


class LatencySearch:
    """Choose the camera's extra latency among ``extras`` (s, ascending; the first is taken
    until the fixes show another)."""

    # window: 10 fixes (0.67 s at 15 Hz), not 6: the line over 6 followed part of a wrong
    # candidate's tilt wobble, and S0 with the camera 0.4 s late landed 248 -> 283 of 300
    # (seeds 100-399, benchmarks/latency_mismatch.py --search; docs/results.md)
    def __init__(self, extras: tuple[float, ...], window: int = 10, warmup: int = 30,
                 sigmas: float = 4.0, clip: float = 0.2, max_gap: float = 0.5,
                 forget: float = 0.99):
        extras = tuple(float(c) for c in extras)
        if not extras or any(not 0 <= c < 2 for c in extras) or list(extras) != sorted(extras) \
                or len(set(extras)) != len(extras):
            raise ValueError(f"latency_search must be distinct ascending latencies in [0, 2) "
                             f"s, got {extras!r}")
        self.extras, self.window, self.warmup, self.sigmas = extras, window, warmup, sigmas
        self.clip2, self.max_gap, self.forget = clip * clip, max_gap, forget
        self.extra = extras[0]  # s, the chosen
        self._chosen = 0
        self._track: list[list] = [[] for _ in extras]  # the last (t, x, y) per candidate
        self._reset_stats()

    def _reset_stats(self) -> None:
        k = len(self.extras)
        # the forgotten sums of the differences to the chosen (n: the effective count)
        self._n, self._s, self._ss = 0.0, [0.0] * k, [0.0] * k

    def _residual(self, k: int, tc: float, p) -> float | None:
        tr = self._track[k]
        if tr and tc - tr[-1][0] > self.max_gap:
            tr.clear()
        res = None
        line = _line(tr)  # (the line fitted to the track so far, at tc)
        if line is not None:
            mt, mx, my, bx, by = line
            ex, ey = p[0] - mx - bx * (tc - mt), p[1] - my - by * (tc - mt)
            res = min(ex * ex + ey * ey, self.clip2)
        tr.append((tc, p[0], p[1]))
        if len(tr) > self.window:
            del tr[0]
        return res

    def observe(self, t_fix: float, points) -> float:
        """A fix stamped ``t_fix``, ``points[k]`` the pad's world position it implies with
        ``extras[k]`` (None where the navdata does not reach back); returns the extra latency
        to cast it with."""
        res = [None if p is None else self._residual(k, t_fix - self.extras[k], p)
               for k, p in enumerate(points)]
        c = res[self._chosen]
        if c is None:
            return self.extra
        f, sm, ss = self.forget, self._s, self._ss
        self._n = f * self._n + 1.0
        for k, r in enumerate(res):
            if r is not None:
                d = r - c
                sm[k] = f * sm[k] + d
                ss[k] = f * ss[k] + d * d
        n = self._n
        if n >= self.warmup:  # another is better beyond doubt: the best of all is taken
            means = [sm[k] / n for k in range(len(res))]
            for k, m in enumerate(means):
                if k != self._chosen and m < 0.0 and \
                        m * m * n > self.sigmas ** 2 * max(ss[k] / n - m * m, 1e-12):
                    best = min(range(len(means)), key=means.__getitem__)
                    self._chosen, self.extra = best, self.extras[best]
                    self._reset_stats()
                    break
        return self.extra

    @property
    def settled(self) -> bool:
        """Whether the choice has stood for ``warmup`` fixes (since the start or its last
        move)."""
        return self._n >= self.warmup

    def spread(self, points) -> tuple[float, float, float] | None:
        """While the choice is unsettled, the chosen cast's expected squared error (m^2:
        xx, xy, yy) if the true latency were any candidate with equal odds: the mean of
        ``(p_k - p_c)(p_k - p_c)'`` over the candidates' implied positions ``points`` (None
        where the navdata does not reach back).  None once settled, or when the chosen one
        does not reach back.  A steady drone's casts agree (no loss of trust); a tilting one's
        differ by the tilt it changed in the unknown latency."""
        pc = points[self._chosen]
        if self.settled or pc is None:
            return None
        xx = xy = yy = 0.0
        n = 0
        for p in points:
            if p is not None:
                dx, dy = p[0] - pc[0], p[1] - pc[1]
                xx, xy, yy, n = xx + dx * dx, xy + dx * dy, yy + dy * dy, n + 1
        return xx / n, xy / n, yy / n

    def track_velocity(self) -> tuple[float, float] | None:
        """The pad's world velocity (m/s) by the best candidate's track so far: the slope of
        the line fitted to its last ``window`` points (the chosen one's, or while the choice
        is unsettled the one with the least mean residual against it); None before 3 points."""
        ks = [i for i, tr in enumerate(self._track) if len(tr) >= 3]
        if not ks:
            return None
        k = self._chosen if self._n == 0 and self._chosen in ks else \
            min(ks, key=self._s.__getitem__)
        line = _line(self._track[k])
        return None if line is None else line[3:]


def _line(tr: list) -> tuple[float, float, float, float, float] | None:
    """The least-squares line through the track's ``(t, x, y)`` points: the means
    ``(t, x, y)`` and the slopes ``(x, y)`` per second; None below 3 points or at one time."""
    n = len(tr)
    if n < 3:
        return None
    mt = sum(q[0] for q in tr) / n
    mx = sum(q[1] for q in tr) / n
    my = sum(q[2] for q in tr) / n
    stt = sum((q[0] - mt) ** 2 for q in tr)
    if stt <= 0.0:
        return None
    return (mt, mx, my, sum((q[0] - mt) * (q[1] - mx) for q in tr) / stt,
            sum((q[0] - mt) * (q[2] - my) for q in tr) / stt)


def default_extras(step: float = 0.05, largest: float = 0.5) -> tuple[float, ...]:
    """0, 0.05, ..., 0.5 s."""
    n = int(math.floor(largest / step + 1e-9))
    return tuple(round(k * step, 9) for k in range(n + 1))
