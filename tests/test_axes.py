"""The landing controllers on both axes: a y offset must shrink as an x offset does.

The reference is the REP-103 sign rule (positive roll accelerates towards -y), not the code:
a drone north of the pad (+y) must roll right (positive roll), one east of it (+x) must pitch
back (negative pitch).  The old y-axis wrapper computed -f(-m, -r), which for a linear law is
f(m, r): positive feedback on y; these tests fail on it."""

import math

import pytest

from mpc_landing.control.axes import AxisPair, AxisPairSettings, MirroredAxis
from mpc_landing.control.base import LandingReference, LandingState
from mpc_landing.control.registry import CONTROLLERS, landing_controller
from mpc_landing.world.plant import PlantConfig, TruthPlant
from mpc_landing.units import world_to_body

TILT = math.radians(12.0)
NAMES = sorted(CONTROLLERS)


@pytest.mark.parametrize("name", NAMES)
def test_first_command_points_back_at_the_pad(name):
    ctl = landing_controller(name, TILT, 0.0)
    ref = LandingReference(height=1.5, fov=False, cone=False)
    north = ctl.step(0.0, LandingState(rel_position=(0.0, 0.5), height=1.5), ref)
    ctl = landing_controller(name, TILT, 0.0)
    east = ctl.step(0.0, LandingState(rel_position=(0.5, 0.0), height=1.5), ref)
    assert north.roll > 0 and east.pitch < 0, (north, east)


@pytest.mark.parametrize("name", NAMES)
def test_a_y_offset_shrinks_in_closed_loop(name):
    """10 s on the noise-free truth plant from 0.5 m north of a standing pad at the origin."""
    plant = TruthPlant(PlantConfig(), position=(0.0, 0.5, 1.5))
    ctl = landing_controller(name, TILT, 0.0)
    ref = LandingReference(height=1.5, fov=False, cone=False)
    for k in range(300):
        s = plant.state
        st = LandingState(tilt=(s.pitch, s.roll), velocity_body=s.velocity_body,
                          rel_position=s.position[:2], yaw=s.yaw, vz=s.vz, height=s.position[2],
                          yaw_rate=s.yaw_rate)
        plant.step(ctl.step(k * plant.config.dt, st, ref))
    assert abs(plant.state.position[1]) < 0.25, plant.state.position


def test_mirrored_axis_negates_velocity_position_and_reference_only():
    seen = []

    class Probe:
        def reset(self, t, m, c=0.0):
            seen.append(("reset", tuple(m), c))

        def step(self, t, m, r):
            seen.append(("step", tuple(m), r))
            return 0.1

        diagnostics = None

    m = MirroredAxis(Probe())
    m.reset(0.0, (0.01, 0.2, 0.3), 0.05)
    assert m.step(0.0, (0.01, 0.2, 0.3), 0.4) == 0.1  # the command is not negated
    assert seen == [("reset", (0.01, -0.2, -0.3), 0.05), ("step", (0.01, -0.2, -0.3), -0.4)]


def test_axis_pair_errors_are_in_the_yaw_frame():
    # yaw 90 deg: a world +y offset is a body +x offset, flown with pitch
    pair = AxisPair(*(landing_controller("lqr", TILT, 0.0).cx,) * 2)
    st = LandingState(rel_position=(0.0, 0.5), yaw=math.pi / 2, height=1.0)
    ex, ey = pair._errors(st)
    assert ex[2] == pytest.approx(world_to_body(math.pi / 2, 0.0, 0.5)[0]) == pytest.approx(0.5)
    assert ey[2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("field", ["tilt_max", "height_gain", "vz_max", "yaw_gain",
                                   "yaw_rate_max"])
def test_axis_pair_settings_name_the_field(field):
    with pytest.raises(ValueError, match=field):
        AxisPairSettings(**{field: -1.0})


def test_lq_with_integral_action_removes_a_steady_wind_offset():
    """On the truth plant in a steady 1 m/s wind, LQ (K3 = 1) keeps an offset and LQ with
    integral action does not; its augmented closed loop is stable (DARE, closed form)."""
    import numpy as np

    from mpc_landing.control.registry import spec
    from mpc_landing.model import x_axis_model
    from mpc_landing.world.plant import PlantConfig, TruthPlant
    from mpc_landing.messages import Command

    def hold(name):
        ctl = spec(name).axis(math.radians(12.0), 0.0)
        plant = TruthPlant(PlantConfig(wind_mean=(1.0, 0.0)))
        for k in range(1800):
            s = plant.state
            plant.step(Command(pitch=ctl.step(k * 0.033, (s.pitch, s.velocity_body[0],
                                                          s.position[0]), 0.0)))
        return plant.state.position[0]

    assert abs(hold("lqr-k3")) > 0.05
    assert abs(hold("lqr-i")) < 0.005
    lqi = spec("lqr-i").axis(math.radians(12.0), 0.0)
    m = x_axis_model()
    Fa = np.block([[m.F, np.zeros((3, 1))], [m.Ts * np.asarray(m.C).reshape(1, 3), np.ones((1, 1))]])
    Ga = np.vstack([m.G.reshape(3, 1), [[0.0]]])
    assert max(abs(np.linalg.eigvals(Fa - Ga @ lqi.K))) < 1.0
