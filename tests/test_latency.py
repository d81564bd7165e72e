"""The camera's unmodelled latency, searched from the fixes (onboard/latency.py): on tracks made
here from a closed-form tilt wobble, and in a simulated landing whose fixes come late."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mpc_landing.onboard.latency import LatencySearch, default_extras

ROOT = Path(__file__).resolve().parents[1]


def _fixes(true_extra, n=600, rate=15.0, h=1.5, seed=0, pad_velocity=(0.0, 0.0)):
    """Fix stamps and, per candidate extra c, the pad position the fix implies: the pad's
    own, plus h x (the tilt at the frame's real time - the tilt at t - c), plus the drone's
    path between the two instants (dead reckoning makes it the pad's: no error), plus pixel
    noise common to all candidates."""
    rng = np.random.default_rng(seed)
    tilt = lambda t: (0.06 * np.sin(2.1 * t) + 0.03 * np.sin(5.3 * t + 1.0),
                      0.05 * np.cos(1.7 * t) + 0.02 * np.sin(4.1 * t))
    extras = default_extras()
    for k in range(n):
        t = 2.0 + k / rate
        real = t - true_extra
        pad = (1.0 + pad_velocity[0] * real, 2.0 + pad_velocity[1] * real)
        noise = rng.normal(0.0, 0.01, 2)
        pts = []
        for c in extras:
            a, b = tilt(real), tilt(t - c)
            pts.append((pad[0] + h * (a[0] - b[0]) + noise[0],
                        pad[1] + h * (a[1] - b[1]) + noise[1]))
        yield t, pts


@pytest.mark.parametrize("true_extra", [0.15, 0.3, 0.45])
def test_the_search_finds_the_missing_latency(true_extra):
    ls = LatencySearch(default_extras())
    chosen = [ls.observe(t, pts) for t, pts in _fixes(true_extra, pad_velocity=(0.5, -0.2))]
    # within a step of the grid (0.05 s: neighbours differ by less than the noise shows)
    first = next(i for i, c in enumerate(chosen) if c == pytest.approx(true_extra, abs=0.051))
    assert first < 150  # fixes: 10 s at 15 Hz
    assert all(c == pytest.approx(true_extra, abs=0.051) for c in chosen[first:])


@pytest.mark.parametrize("seed", range(5))
def test_exact_stamps_keep_the_configured_latency(seed):
    ls = LatencySearch(default_extras())
    assert {ls.observe(t, pts) for t, pts in _fixes(0.0, n=1500, seed=seed)} == {0.0}


def test_a_gap_or_missing_navdata_is_no_evidence():
    ls = LatencySearch((0.0, 0.3))
    for k in range(100):  # the older candidate never reaches back: nothing is scored on it
        assert ls.observe(k / 15, [(0.1 * math.sin(k), 0.0), None]) == 0.0
    assert ls.observe(1000.0, [(5.0, 5.0), (9.0, 9.0)]) == 0.0  # (after a gap: a new track)


@pytest.mark.parametrize("extras", [(), (0.1, 0.05), (0.0, 0.0), (-0.1, 0.0), (0.0, 2.0),
                                    (0.0, math.nan)])
def test_bad_candidates_are_named(extras):
    with pytest.raises(ValueError, match="latency_search"):
        LatencySearch(extras)


def _landing(error, search, seed):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import latency_mismatch as lm
    finally:
        sys.path.pop(0)
    return lm._fly((lm.scenario("s0_calm"), seed, "mpc", error, search))


def test_a_late_camera_costs_the_landing_unless_the_lander_searches_its_latency():
    # S0 seed 2 with fixes 0.3 s later than stamped: taken as exact, the drone loses the pad;
    # searched, it lands (benchmarks/latency_mismatch.py: 7 / 100 -> 67 / 100)
    ok, _, where = _landing(0.3, False, 2)
    assert not ok and where == "acquire"
    ok, err, _ = _landing(0.3, True, 2)
    assert ok and err < 0.05
    # and the simulation this process flies next is the plain one again
    import mpc_landing.trials.simulated as loop
    from mpc_landing.onboard.lander import LanderSettings
    from mpc_landing.world.camera import SimCamera

    assert loop.SimCamera is SimCamera and loop.LanderSettings is LanderSettings


@pytest.mark.parametrize("seed,what", [
    (7, "seed 0's story (a switch on the 40th fix, the pad lost at once) until the height "
        "filter: seed 0 then landed without the fixes, and seed 7 took its place"),
    (6, "the pad lost after 13 fixes, the search unsettled")])
def test_the_pads_velocity_learnt_from_wrong_casts_is_the_searchs_best_tracks(seed, what):
    """S0, the camera 0.4 s late: the velocity learnt from fixes cast with a latency found
    wrong (or not yet found), extrapolated once the pad was lost, led the search away (30 s in
    ACQUIRE).  Taken from the search's best track instead, the drone finds the pad again and
    lands (benchmarks/latency_mismatch.py --search: 0.4 s, 42 -> 82 / 100)."""
    from mpc_landing.onboard.estimation import PadEstimator

    # (the fixes' spread, which also saves them, left out)
    _fails_without_then_lands(seed, (PadEstimator, "forget_velocity",
                                     lambda self, v=(0.0, 0.0): None),
                              (LatencySearch, "spread", lambda self, points: None), what=what)


@pytest.mark.parametrize("true_extra", [0.0, 0.3])
def test_the_best_track_gives_the_pads_velocity_before_the_search_settles(true_extra):
    """track_velocity: the slope of the best candidate's track, the pad's own velocity,
    within 0.05 m/s after 20 fixes (unsettled: the search needs 30), and after 200."""
    v = (0.4, -0.2)
    search = LatencySearch(default_extras())
    assert search.track_velocity() is None
    for k, (t, pts) in enumerate(_fixes(true_extra, n=200, pad_velocity=v)):
        search.observe(t, pts)
        if k == 19:
            assert not search.settled
            assert np.allclose(search.track_velocity(), v, atol=0.05)
    assert search.settled
    assert np.allclose(search.track_velocity(), v, atol=0.05)


def test_a_line_over_ten_fixes_finds_the_latency_that_six_missed():
    """S0 seed 1, the camera 0.4 s late: the line over the last 6 fixes followed part of the
    wrong candidate's tilt wobble, the search never left 0 and the drone lost the pad for
    good (ACQUIRE's timeout); over 10 it chooses 0.35 s and lands (latency_mismatch.py
    --search, seeds 100-399: 248 -> 283 / 300)."""
    import functools

    from mpc_landing.onboard import lander

    search, spread = lander.LatencySearch, LatencySearch.spread
    reset = lander.Lander._velocity_from_search
    try:  # (the fixes' spread and the reset on a loss once settled, which also save it, left out)
        LatencySearch.spread = lambda self, points: None
        lander.Lander._velocity_from_search = \
            lambda self: reset(self) if not self.latency.settled else None
        lander.LatencySearch = functools.partial(search, window=6)
        ok, _, where = _landing(0.4, True, 1)
        assert not ok and where == "acquire"
        lander.LatencySearch = search
        ok, err, _ = _landing(0.4, True, 1)
        assert ok and err < 0.05
    finally:
        lander.LatencySearch, LatencySearch.spread = search, spread
        lander.Lander._velocity_from_search = reset


def test_an_unsettled_search_spreads_the_fix_over_its_candidates():
    """The chosen cast's expected squared error when the true latency is any candidate with
    equal odds: the mean outer product of the casts' differences from the chosen one's."""
    ls = LatencySearch((0.0, 0.1, 0.2))
    pts = [(1.0, 2.0), (1.3, 1.6), None]  # (the oldest does not reach back)
    ls.observe(5.0, pts)
    # (0, 0) and (0.3, -0.4) from the chosen (the first), over the two that reach back
    assert ls.spread(pts) == pytest.approx((0.045, -0.06, 0.08))
    assert ls.spread([None, (1.3, 1.6), (0.0, 0.0)]) is None  # the chosen one does not reach
    ls = LatencySearch((0.0, 0.1, 0.2))
    for t, p in _fixes(0.0, n=ls.warmup + 10):  # settled: the fixes showed the latency
        ls.observe(t, p[:3])
    assert ls.settled and ls.spread(pts) is None


def test_a_fix_of_a_latency_not_yet_found_is_trusted_as_far_as_its_candidates_agree():
    """S0 seed 15, the camera 0.4 s late: the first fixes, cast at 0 s while the drone tilts,
    pulled the estimate along with the tilt and the drone lost the pad for good; each fix's
    covariance widened by its candidates' spread until the search settles, it lands
    (latency_mismatch.py --search, seeds 100-399: 283 -> 296 / 300)."""
    _fails_without_then_lands(15, (LatencySearch, "spread", lambda self, points: None))


def test_a_pad_lost_after_a_wrong_settle_keeps_the_searchs_velocity():
    """S0 seed 20, the camera 0.4 s late: the search settled on 0 s, wrongly; once the pad was
    lost, the filter's velocity learnt from those casts carried the standing pad's estimate
    about 10 m in 30 s (ACQUIRE's timeout).  Reset on every loss, not only while unsettled, to
    the search's best track, it lands (latency_mismatch.py --search, seeds 0-299: 295 -> 299)."""
    from mpc_landing.onboard.lander import Lander

    reset = Lander._velocity_from_search  # (as it was: only while the search is unsettled)
    _fails_without_then_lands(20, (Lander, "_velocity_from_search",
                                   lambda self: reset(self) if not self.latency.settled
                                   else None))


def _fails_without_then_lands(seed, *patches, what=None):
    """S0 ``seed``, the camera 0.4 s late, searched: with each (owner, name, value) of
    ``patches`` set it fails in ACQUIRE; as the code is, it lands (``what``: the story)."""
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    try:
        for owner, name, value in patches:
            setattr(owner, name, value)
        ok, _, where = _landing(0.4, True, seed)
        assert not ok and where == "acquire", what
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)
    ok, err, _ = _landing(0.4, True, seed)
    assert ok and err < 0.05, what

