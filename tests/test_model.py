import math

import numpy as np
import pytest

from mpc_landing import model as Mo
from mpc_landing.units import MDEG_PER_RAD


def test_thesis_matrices_exact():
    m = Mo.thesis_axis_model()
    np.testing.assert_array_equal(m.F, [[0.97, 0, 0], [-0.003, 0.99, 0], [0, 0.033, 1]])
    np.testing.assert_array_equal(m.G.ravel(), [0.03, 0, 0])
    np.testing.assert_array_equal(m.C, [[0, 0, 1]])
    assert m.units == "navdata"


def test_si_model_closed_form():
    m = Mo.x_axis_model()
    # v[m/s] gains 0.003 mm/s per mdeg = 0.003 * MDEG_PER_RAD / 1000 m/s per rad, sign +
    assert m.F[1, 0] == pytest.approx(0.003 * MDEG_PER_RAD / 1000.0, rel=1e-12)
    np.testing.assert_allclose(np.diag(m.F), [0.97, 0.99, 1.0])
    assert m.G[0, 0] == pytest.approx(0.03)
    steady = m.F[1, 0] / (1 - m.F[1, 1])
    assert steady == pytest.approx(17.19, abs=0.01)  # m/s per rad


def test_y_axis_sign():
    # Roll right side down (> 0) must push the drone towards -y (REP-103 y is left).
    assert Mo.y_axis_model().F[1, 0] < 0
    assert Mo.x_axis_model().F[1, 0] > 0


def test_si_and_navdata_responses_agree():
    nav, si = Mo.thesis_axis_model(), Mo.x_axis_model()
    u_nav = -5000.0  # 5 deg nose down
    xn, xs = np.zeros(3), np.zeros(3)
    for _ in range(100):
        xn, xs = nav.step(xn, u_nav), si.step(xs, math.radians(5.0))
    assert xs[2] == pytest.approx(xn[2] / 1000.0, rel=1e-12)
    assert xs[0] == pytest.approx(-xn[0] / MDEG_PER_RAD, rel=1e-12)


def test_resample_round_trip():
    m = Mo.thesis_axis_model()
    fine = m.resample(0.011)
    back = fine.resample(0.033)
    np.testing.assert_allclose(back.F, m.F, atol=1e-12)
    np.testing.assert_allclose(back.G, m.G, atol=1e-12)
    # three fine steps equal one coarse step under a held input
    x = np.array([100.0, 50.0, 10.0])
    y = x
    for _ in range(3):
        y = fine.step(y, 700.0)
    np.testing.assert_allclose(y, m.step(x, 700.0), rtol=1e-10)


def test_arx_polynomials_against_polymul():
    m = Mo.thesis_axis_model()
    A, B = Mo.arx_polynomials(m)
    np.testing.assert_allclose(A, np.polymul(np.polymul([1, -0.97], [1, -0.99]), [1, -1]),
                               atol=1e-12)
    np.testing.assert_allclose(B, [0, 0, 0, -0.03 * 0.003 * 0.033], atol=1e-15)


def test_first_order_models():
    vz = Mo.vertical_model()
    assert vz.F[0, 0] == pytest.approx(math.exp(-0.033 * 1.4))
    assert vz.F[0, 0] + vz.G[0, 0] == pytest.approx(1.0)  # unit static gain
    with pytest.raises(ValueError, match="time_constant"):
        Mo.first_order_model(0.0)


def test_plant32_static_gain():
    A, B = Mo.plant32()
    assert sum(B) / sum(A) == pytest.approx(0.0062 / 0.0061)


def test_bad_model():
    with pytest.raises(ValueError, match="Ts"):
        Mo.AxisModel(np.eye(2), [[1], [0]], [[1, 0]], Ts=0.0)


def test_si_output_is_position_in_metres():
    np.testing.assert_allclose(Mo.x_axis_model().C, [[0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(Mo.y_axis_model().C, [[0, 0, 1]], atol=1e-15)
