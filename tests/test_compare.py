import math

import numpy as np
import pytest

from mpc_landing.thesis.compare import Run, Scenario, compare, metrics, scenarios, to_json

TILT = math.radians(12.0)


def test_metrics_on_a_closed_form_response():
    # y = 1 - exp(-t/tau): no overshoot, 5 % settling at tau ln 20, IAE = tau (long run).
    tau, dt = 2.0, 0.001
    t = np.arange(0, 40, dt)
    x = 1 - np.exp(-t / tau)
    run = Run(t, np.ones_like(t), x, np.zeros_like(t), np.full_like(t, 0.5 * TILT), False)
    sc = Scenario("s", "", 40.0, step=1.0)
    m = metrics(sc, run, TILT)
    assert m["overshoot_pct"] == pytest.approx(0.0)
    assert m["settling_s"] == pytest.approx(tau * math.log(20), abs=2 * dt)
    assert m["iae_m_s"] == pytest.approx(tau, rel=1e-3)
    assert m["over_limit_s"] == 0.0
    assert m["effort_rad2_s"] == pytest.approx((0.5 * TILT) ** 2 * 40, rel=1e-3)
    assert m["stable"]


def test_metrics_flag_a_limit_cycle():
    t = np.arange(0, 30, 0.033)
    u = 0.3 * np.sign(np.sin(2 * math.pi * t))  # bang-bang beyond the limit
    run = Run(t, np.ones_like(t), np.ones_like(t), np.zeros_like(t), u, False)
    m = metrics(Scenario("s", "", 30.0, step=1.0), run, TILT)
    assert not m["stable"] and m["over_limit_s"] > 25


@pytest.fixture(scope="module")
def results():
    res, _ = compare(names=["lqr", "lqr-k3", "mpc"])
    return res


def test_mpc_never_commands_beyond_the_tilt_limit(results):
    for sc, rows in results.items():
        assert rows["mpc"]["over_limit_s"] == 0.0, sc
        assert rows["mpc"]["peak_tilt_deg"] <= 12.0 + 1e-9, sc


def test_mpc_beats_lq_k3_1_where_the_issue_asks(results):
    assert results["c_step_5m"]["mpc"]["settling_s"] < results["c_step_5m"]["lqr-k3"]["settling_s"]
    for sc in ("d_track_0.5", "d_track_1.5"):
        assert results[sc]["mpc"]["tracking_rms_m"] < results[sc]["lqr-k3"]["tracking_rms_m"]


def test_delay_250ms_mpc_stable_where_lq_k3_8_is_not(results):
    row = results["b_delay_250ms"]
    assert row["mpc"]["stable"] and not row["lqr"]["stable"]


def test_json_has_no_infinities(results):
    assert "Infinity" not in to_json(results)


def test_scenarios_cover_the_issue():
    names = [s.name for s in scenarios()]
    assert len(names) == 9 and names[0] == "a_step_1m"
