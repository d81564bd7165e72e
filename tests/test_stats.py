import pytest
from hypothesis import given, strategies as st
from scipy.stats import binomtest

from mpc_landing.stats import count_failures, failure_kind, wilson_interval


@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_matches_scipy(kn):
    k, n = kn
    ref = binomtest(k, n).proportion_ci(0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-9) and hi == pytest.approx(ref.high, abs=1e-9)


def test_wilson_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_failures_of_one_kind_count_together():
    """Measured values (decimals) are masked; whole numbers (retries, timeouts) stay."""
    assert failure_kind("struck the pad's side 0.31 m below its top") == \
        failure_kind("struck the pad's side 0.12 m below its top") == \
        "struck the pad's side … m below its top"
    assert failure_kind("timeout in acquire after 30 s") == "timeout in acquire after 30 s"
    assert count_failures(["touchdown would tip: 1.20 m/s over the pad", None, "",
                           "pad ran away: go around; 3 retries used",
                           "touchdown would tip: 1.05 m/s over the pad"]) == {
        "touchdown would tip: … m/s over the pad": 2,
        "pad ran away: go around; 3 retries used": 1}
