"""The vehicle model file (model.VehicleModel) and the controllers built on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mpc_landing.control.registry import CONTROLLERS, landing_controller
from mpc_landing.model import AR_DRONE, ModelFileError, VehicleModel, x_axis_model


def test_the_ar_drone_model_gives_the_thesis_figures():
    # Sect. 4.3: p = (0.03, 0.97, -0.003, 0.99) -> 17.2 m/s per rad (the issue-12 figure);
    # the tilt and velocity time constants from the poles: -Ts / ln(p1), -Ts / ln(p3)
    assert AR_DRONE.speed_per_tilt == pytest.approx(17.19, abs=0.01)
    assert AR_DRONE.tilt_time_constant == pytest.approx(-0.033 / math.log(0.97))
    assert AR_DRONE.velocity_time_constant == pytest.approx(-0.033 / math.log(0.99))
    # the same steady speed from the SI axis model's own DC gain (an independent route)
    m = x_axis_model(AR_DRONE.p)
    F, G = np.asarray(m.F), np.asarray(m.G)
    x = np.linalg.solve(np.eye(2) - F[:2, :2], G[:2, 0])  # tilt, velocity per unit command
    assert x[1] == pytest.approx(AR_DRONE.speed_per_tilt, rel=1e-9)


def test_a_model_file_round_trips(tmp_path):
    m = VehicleModel("quad", (0.17, 0.83, -0.0055, 0.99), 0.57, 0.22, 0.033)
    m.save(tmp_path / "m.toml", {"pitch_fit_tilt_pct": 95.0, "note": "x"})
    assert VehicleModel.load(tmp_path / "m.toml") == m
    px4 = VehicleModel("px4", (0.17, 0.83, -0.0055, 0.99), odometry_bias_std=0.3,
                       odometry_bias_tau=1.0, accelerometer=False, attitude_std=0.022,
                       altitude_std=0.0, contact_height=0.06)
    px4.save(tmp_path / "px4.toml")
    assert VehicleModel.load(tmp_path / "px4.toml") == px4


@pytest.mark.parametrize("text,what", [
    ("p = [0.1, 0.9]", "p: four"), ("p = [0.1, 1.2, -0.003, 0.99]", "p1 must be"),
    ("p = [0.1, 0.9, 0.003, 0.99]", "p2 must be"), ("p = [0.1, 0.9, -0.003, 0.99]\ndelay = 3",
                                                    "delay must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\nvz_time_constant = 'fast'", "vz_time_constant must be a number"),
    ("q = 1", "unknown keys q"),
    ("p = [0.1, 0.9, -0.003, 0.99]\naccelerometer = 1", "accelerometer must be true or false"),
    ("p = [0.1, 0.9, -0.003, 0.99]\nodometry_bias_std = -0.1", "odometry_bias_std must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\nodometry_bias_tau = 0", "odometry_bias_tau must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\nattitude_std = 0", "attitude_std must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\ncontact_height = 0.9", "contact_height must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\naltitude_std = -0.01", "altitude_std must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\naltitude_std = true", "altitude_std must be"),
    ("p = [0.1, 0.9, -0.003, 0.99]\ncontact_height = true", "contact_height must be a number"), ("name = 'x'", "no p"), ("p = [", "not valid TOML")])
def test_a_bad_model_file_names_what_is_wrong(tmp_path, text, what):
    f = tmp_path / "m.toml"
    f.write_text(text)
    with pytest.raises(ModelFileError, match=what):
        VehicleModel.load(f)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_any_bytes_are_a_model_or_one_clear_error(tmp_path, data):
    f = tmp_path / "m.toml"
    f.write_bytes(data)
    try:
        VehicleModel.load(f)
    except ModelFileError:
        pass


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(["p", "delay", "Ts", "name", "vz_time_constant",
                                        "odometry_bias_std", "odometry_bias_tau", "contact_height",
                                        "accelerometer", "attitude_std", "altitude_std"]),
                       st.one_of(st.floats(allow_nan=True), st.integers(), st.text(max_size=5),
                                 st.lists(st.floats(allow_nan=True), max_size=5),
                                 st.booleans())))
def test_any_values_are_a_model_or_one_clear_error(tmp_path, values):
    import json

    f = tmp_path / "m.toml"
    lines = []
    for k, v in values.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
            lines.append(f"{k} = {v}")
        elif isinstance(v, list):
            lines.append(f"{k} = [{', '.join('nan' if x != x else repr(x) for x in v)}]"
                         .replace("inf", "inf"))
        else:
            lines.append(f"{k} = {json.dumps(v)}")
    f.write_text("\n".join(lines))
    try:
        VehicleModel.load(f)
    except ModelFileError:
        pass


def test_the_autopilots_models_read_their_ekfs_altitude_as_it_is():
    # (identify writes altitude_std 0; the AR.Drone's sonar is filtered, onboard/height.py)
    from pathlib import Path

    models = Path(__file__).parents[1] / "experiments" / "models"
    for f in sorted(models.glob("*.toml")):
        assert VehicleModel.load(f).altitude_std == 0.0, f.name
    assert AR_DRONE.altitude_std == 0.01


def test_the_controllers_are_designed_on_the_model_they_are_given():
    fast = VehicleModel("quad", (0.17, 0.83, -0.0055, 0.99), 0.57, 0.22, 0.033)
    for name in ("mpc", "lqr", "lqr-i"):
        a = landing_controller(name, math.radians(12), 0.1)
        b = landing_controller(name, math.radians(12), 0.1, fast)
        assert type(a) is type(b)
    # the LQ gains change with the model (a faster tilt: a different Riccati solution)
    ka = landing_controller("lqr", math.radians(12), 0.1).cx.K
    kb = landing_controller("lqr", math.radians(12), 0.1, fast).cx.K
    assert not np.allclose(ka, kb)
    unsupported = [n for n, c in CONTROLLERS.items() if not c.models]
    assert unsupported  # (the thesis's SISO designs are the AR.Drone's)
    with pytest.raises(ValueError, match="designed on the AR.Drone's model only"):
        landing_controller(unsupported[0], math.radians(12), 0.1, fast)
