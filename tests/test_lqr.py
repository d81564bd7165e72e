import math

import numpy as np
import pytest

from mpc_landing.thesis.axis_sim import simulate_state_space
from mpc_landing.control.lqr import StateFeedback, ThesisGains, si_controller, thesis_lq_gains
from mpc_landing.model import thesis_axis_model, x_axis_model, y_axis_model


def test_si_controller_reproduces_the_navdata_design():
    g = thesis_lq_gains((100, 100, 100), 1.0)
    nav = simulate_state_space(thesis_axis_model(), StateFeedback(g.as_K()), 1000.0, 300)
    si = simulate_state_space(x_axis_model(), si_controller(g, "x"), 1.0, 300)
    np.testing.assert_allclose(si.y, nav.y / 1000.0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(si.u, -np.radians(nav.u / 1000.0), rtol=1e-9, atol=1e-15)


def test_y_axis_controller_converges():
    g = thesis_lq_gains((100, 100, 100), 1.0)
    r = simulate_state_space(y_axis_model(), si_controller(g, "y"), 1.0, 900)
    assert r.y[-1] == pytest.approx(1.0, abs=1e-3)


def test_saturation_and_k3_variant():
    g = thesis_lq_gains((100, 100, 100), 1.0)
    k3 = ThesisGains(g.K1, g.K2, 1.0)
    assert k3.as_K()[0, 0] == 1.0
    ctl = si_controller(g, "x", tilt_max=math.radians(12))
    u = ctl.step(0.0, np.zeros(3), 5.0)
    assert u == pytest.approx(math.radians(12))
    assert ctl.diagnostics.u_unsaturated > u


def test_gain_shape_checked():
    with pytest.raises(ValueError, match="single row"):
        StateFeedback(np.ones((2, 3)))
