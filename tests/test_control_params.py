"""Config dataclasses: validation names the bad key. Also provides `example_params()` for the other
test_control_* files (values mirror the YAML shape published in docs/control.md)."""
import dataclasses
import math

import pytest
from hypothesis import given, strategies as st

from companion.control.params import (AttitudeParams, BacksteppingParams, ControlParams, LadrcParams,
                                      MissionParams, MixerParams, NetworkParams, PositionParams, VehicleParams)


def example_params(**network_overrides) -> ControlParams:
    net = dict(neurons=10, kernel="gaussian", width=1.0, kappa=1e-6, input_scale=(0.5, 2.0, 20.0),
               q=0.5, nu=0.9, step=0.05, step_frac=0.05, classical_step=0.1, negative_weights="abs",
               weight_floor=1e-3, fusion="residual", blend_lambda=0.5, online=True, deriv_cutoff_hz=20.0,
               gamma_limit=20.0, model_file=None, weight_limit=1000.0)
    net.update(network_overrides)
    return ControlParams(
        vehicle=VehicleParams(mass_kg=26.8, payload_kg=0.0, gravity_mps2=9.8, inertia_kgm2=(2.28, 2.28, 3.857),
                              torque_max_nm=(125.6, 125.6, 4.0), thrust_max_n=480.0,
                              mixer=MixerParams(arm_m=0.523259, yaw_moment_per_thrust_m=0.044967,
                                                idle_speed_fraction=0.190907, output_range=(0.0, 1.0))),
        attitude=AttitudeParams(law="ladrc", ladrc=LadrcParams(settle_time_s=(0.5, 0.5, 2.0), k_eso=5.0,
                                                                     observer="angle"),
                                backstepping=BacksteppingParams(k1=(8.0, 8.0, 3.0), k2=(8.0, 8.0, 3.0),
                                                                k3=(1.0, 1.0, 1.0)),
                                observer_input="motors"),
        network=NetworkParams(**net),
        position=PositionParams(kp_pos=(1.0, 1.0), kp_vel=(2.0, 3.0), ki_vel=(0.4, 1.0), vel_max_xy_mps=2.0,
                                vel_max_z_mps=1.0, accel_max_xy_mps2=4.0, integ_max_xy_mps2=2.0,
                                integ_max_z_mps2=4.0, tilt_max_rad=math.radians(25.0), thrust_min_n=20.0,
                                thrust_max_n=480.0),
        mission=MissionParams(waypoints_ned=((0, 0, -2), (4, 0, -2), (4, 4, -2), (0, 4, -2), (0, 0, -2)),
                              takeoff_speed_mps=0.4, cruise_speed_mps=0.5, land_speed_mps=0.5, hold_s=3.0,
                              yaw_rad=0.0),
    )


def test_example_params_valid():
    p = example_params()
    assert p.vehicle.inertia_kgm2[2] == 3.857


@pytest.mark.parametrize("section,key,value", [
    ("vehicle", "mass_kg", -1.0), ("vehicle", "inertia_kgm2", (1.0, 2.0)), ("vehicle", "torque_max_nm", (1, 1, 0)),
    ("network", "kernel", "laplace"), ("network", "q", 1.5), ("network", "nu", 0.0), ("network", "fusion", "mix"),
    ("network", "negative_weights", "complex"), ("network", "neurons", 0), ("network", "online", "yes"),
    ("position", "tilt_max_rad", 2.0), ("position", "kp_pos", (1.0,)), ("mission", "waypoints_ned", ((0, 0, 1),)),
    ("mission", "hold_s", -1.0),
])
def test_bad_value_names_key(section, key, value):
    p = example_params()
    sub = getattr(p, section)
    with pytest.raises(ValueError, match=rf"'{section}\.{key}"):
        dataclasses.replace(sub, **{key: value})


def test_bad_law_names_key():
    with pytest.raises(ValueError, match="attitude.law"):
        dataclasses.replace(example_params().attitude, law="pid")


def test_no_defaults_in_dataclasses():
    # every default value lives in companion/default.yaml, not here
    for cls in (VehicleParams, LadrcParams, BacksteppingParams, AttitudeParams, NetworkParams, PositionParams,
                MissionParams, ControlParams):
        for f in dataclasses.fields(cls):
            assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, (cls, f.name)


@given(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(["width", "gamma_limit", "deriv_cutoff_hz"]))
def test_positive_fields_reject_or_accept_consistently(value, key):
    ok = math.isfinite(value) and value > 0
    try:
        dataclasses.replace(example_params().network, **{key: value})
    except ValueError as e:
        assert not ok and f"network.{key}" in str(e)
    else:
        assert ok
