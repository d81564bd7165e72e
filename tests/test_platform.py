import math

import numpy as np
import pytest

from mpc_landing.world import platform as P


def test_standing():
    s = P.standing((1.0, 2.0), 0.3).state(10.0)
    np.testing.assert_allclose(s.position, [1.0, 2.0])
    np.testing.assert_allclose(s.velocity, [0.0, 0.0])


def test_constant_velocity():
    s = P.constant_velocity(0.5, (0.0, 1.0), math.pi / 2).state(4.0)
    np.testing.assert_allclose(s.position, [0.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(s.velocity, [0.0, 0.5], atol=1e-12)


def test_accelerate_brake_distance_closed_form():
    prof = P.accelerate_brake(cruise=1.0, accel=0.5, t_brake=10.0, decel=0.25)
    # ramp 2 s (1 m), cruise 8 s (8 m), brake 4 s (2 m): 11 m, then standing
    assert prof.state(1.0).position[0] == pytest.approx(0.25 * 1.0)
    assert prof.state(14.0).position[0] == pytest.approx(11.0)
    assert prof.state(30.0).position[0] == pytest.approx(11.0)
    assert prof.state(12.0).velocity[0] == pytest.approx(0.5)


def test_stop_and_go_average_speed():
    prof = P.stop_and_go(speed=1.0, go=3.0, stop=2.0, accel=1.0, duration=100.0)
    cycle = 1 + 3 + 1 + 2  # s
    # per cycle: 0.5 + 3 + 0.5 = 4 m
    assert prof.state(10 * cycle).position[0] == pytest.approx(40.0)


def test_constant_turn_is_a_circle():
    v, w = 1.0, 0.2
    prof = P.ConstantTurn(v, w)
    centre = np.array([0.0, v / w])
    for t in np.linspace(0, 30, 7):
        s = prof.state(t)
        assert np.linalg.norm(s.position - centre) == pytest.approx(v / w, rel=1e-12)
        assert s.yaw == pytest.approx(w * t)
        assert np.linalg.norm(s.velocity) == pytest.approx(v)


def test_bad_profile():
    with pytest.raises(ValueError, match="times"):
        P.SpeedProfile(times=(1.0,), speeds=(0.0,))


def test_an_emulated_drones_robot_drives_from_its_take_off():
    """An emulator's drone rests on the floor through its pre-flight (seconds: parameters,
    modes): the robot waits for the take-off, as the SITL world's waits for the landing's
    start.  (It drove from the emulator's boot, and a 3.4 s pre-flight left the moving pad
    4 m off by the first step: 12 of 20 PX4 target rehearsals ended at the geofence.)  The
    simulated closed loop, whose drone starts in the air, drives from t = 0."""
    from mpc_landing.messages import Command
    from mpc_landing.world.scenario import Scenario
    from mpc_landing.world.world import SimWorld

    sc = Scenario.load("target_moving")  # (0.5 m/s east)
    floor = SimWorld(Scenario(**{**sc.values(), "start": (-1.0, 0.6, 0.0)}), 0, None,
                     "surrogate", floor=True)
    for _ in range(60):
        floor.send(Command())
    assert floor.pad.position == pytest.approx((0.0, 0.0)) and floor.t > 1.0
    assert floor.pad_at(floor.t).velocity == (0.0, 0.0)  # (its odometry says so too)
    t0 = floor.t
    floor.lift_off()
    for _ in range(30):
        floor.send(Command())
    assert floor.pad.position[0] == pytest.approx(0.5 * (floor.t - t0))
    assert floor.pad.velocity == pytest.approx((0.5, 0.0))
    air = SimWorld(sc, 0, None, "surrogate")
    for _ in range(30):
        air.send(Command())
    assert air.pad.position[0] == pytest.approx(0.5 * air.t) and air.pad.t == air.t
