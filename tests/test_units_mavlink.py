"""NED/FRD <-> ENU/FLU (units.py) both ways, against scipy's rotations as the independent
reference: the same physical attitude written in both conventions maps a body vector to the
same world vector."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mpc_landing import units

angle = st.floats(-3.0, 3.0)
tilt = st.floats(-1.4, 1.4)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_vectors_both_ways(x, y, z):
    assert units.ned_to_enu(*units.enu_to_ned(x, y, z)) == (x, y, z)
    assert units.frd_to_flu(*units.flu_to_frd(x, y, z)) == (x, y, z)
    assert units.enu_to_ned(1.0, 0.0, 0.0) == (0.0, 1.0, -0.0)  # east is NED's y
    assert units.flu_to_frd(0.0, 1.0, 0.0) == (0.0, -1.0, -0.0)  # left is FRD's -y


@settings(max_examples=300)
@given(tilt, tilt, angle)
def test_euler_conventions_describe_the_same_attitude(roll, pitch, yaw):
    # REP-103: body FLU in world ENU, R = Rz(yaw) Ry(pitch') Rx(roll) with pitch' the
    # right-handed angle about +y (left): our "nose down > 0" pitch is exactly that
    r_enu_flu = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    froll, fpitch, fyaw = units.euler_flu_to_frd(roll, pitch, yaw)
    r_ned_frd = Rotation.from_euler("ZYX", [fyaw, fpitch, froll])
    for v_flu in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0.3, -0.7, 0.2]):
        w_enu = r_enu_flu.apply(v_flu)
        w_ned = r_ned_frd.apply(units.flu_to_frd(*v_flu))
        assert units.ned_to_enu(*w_ned) == pytest.approx(tuple(w_enu), abs=1e-9)
    back = units.euler_frd_to_flu(froll, fpitch, fyaw)
    assert back[0] == pytest.approx(roll) and back[1] == pytest.approx(pitch)
    assert math.cos(back[2] - yaw) == pytest.approx(1.0)


@settings(max_examples=300)
@given(tilt, tilt, angle)
def test_quaternions_match_scipy_and_invert(roll, pitch, yaw):
    q = units.quaternion_from_euler_frd(roll, pitch, yaw)
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    assert np.allclose(q, (w, x, y, z), atol=1e-12) or np.allclose(q, (-w, -x, -y, -z),
                                                                     atol=1e-12)
    r, p, yw = units.euler_frd_from_quaternion(q)
    assert (r, p) == pytest.approx((roll, pitch), abs=1e-9)
    assert math.cos(yw - yaw) == pytest.approx(1.0, abs=1e-12)


def test_headings():
    assert units.yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)  # east
    assert units.yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)  # north
    assert units.yaw_ned_to_enu(math.pi) == pytest.approx(-math.pi / 2)  # south


@settings(max_examples=300)
@given(tilt, tilt, angle, st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50))
def test_body_frd_vectors_in_ned_match_scipy_and_invert(roll, pitch, yaw, x, y, z):
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    ned = units.frd_to_ned((x, y, z), roll, pitch, yaw)
    assert ned == pytest.approx(tuple(r.apply([x, y, z])), abs=1e-9)
    assert units.ned_to_frd(ned, roll, pitch, yaw) == pytest.approx((x, y, z), abs=1e-9)
