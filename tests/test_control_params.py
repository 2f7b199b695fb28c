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
                              yaw_rad=0.0, land_crawl_speed_mps=0.3, land_crawl_height_m=1.0,
                              land_below_home_m=0.5),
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


# ------------------------------------------------------------------ every check, exact message (issue 12)
def _section(path):
    obj = example_params()
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


NAN, INF = math.nan, math.inf
REFUSED = [
    ("vehicle.mixer", "arm_m", 0.0, "vehicle.mixer.arm_m", "must be a finite number > 0, got 0.0"),
    ("vehicle.mixer", "yaw_moment_per_thrust_m", -1.0, "vehicle.mixer.yaw_moment_per_thrust_m",
     "must be a finite number > 0, got -1.0"),
    ("vehicle.mixer", "idle_speed_fraction", NAN, "vehicle.mixer.idle_speed_fraction", "must be a finite number, got nan"),
    ("vehicle.mixer", "idle_speed_fraction", 1.0, "vehicle.mixer.idle_speed_fraction", "must be in [0, 1), got 1.0"),
    ("vehicle.mixer", "idle_speed_fraction", -0.1, "vehicle.mixer.idle_speed_fraction", "must be in [0, 1), got -0.1"),
    ("vehicle.mixer", "output_range", (0.0,), "vehicle.mixer.output_range",
     "must be [value at throttle 0, at throttle 1], got (0.0,)"),
    ("vehicle.mixer", "output_range", "01", "vehicle.mixer.output_range",
     "must be [value at throttle 0, at throttle 1], got '01'"),
    ("vehicle.mixer", "output_range", (0.0, NAN), "vehicle.mixer.output_range[1]", "must be a finite number, got nan"),
    ("vehicle.mixer", "output_range", (INF, 1.0), "vehicle.mixer.output_range[0]", "must be a finite number, got inf"),
    ("vehicle.mixer", "output_range", (1.0, 1.0), "vehicle.mixer.output_range",
     "throttle-1 value must exceed the throttle-0 one, got (1.0, 1.0)"),
    ("vehicle", "mass_kg", 0.0, "vehicle.mass_kg", "must be a finite number > 0, got 0.0"),
    ("vehicle", "mass_kg", "26", "vehicle.mass_kg", "must be a finite number > 0, got '26'"),
    ("vehicle", "mass_kg", INF, "vehicle.mass_kg", "must be a finite number > 0, got inf"),
    ("vehicle", "payload_kg", NAN, "vehicle.payload_kg", "must be a finite number, got nan"),
    ("vehicle", "payload_kg", "1", "vehicle.payload_kg", "must be a finite number, got '1'"),
    ("vehicle", "payload_kg", -0.1, "vehicle.payload_kg", "must be >= 0, got -0.1"),
    ("vehicle", "gravity_mps2", 0.0, "vehicle.gravity_mps2", "must be a finite number > 0, got 0.0"),
    ("vehicle", "inertia_kgm2", (1.0, 2.0), "vehicle.inertia_kgm2",
     "must be a list of 3 numbers (roll, pitch, yaw), got (1.0, 2.0)"),
    ("vehicle", "inertia_kgm2", "abc", "vehicle.inertia_kgm2",
     "must be a list of 3 numbers (roll, pitch, yaw), got 'abc'"),
    ("vehicle", "inertia_kgm2", (1.0, 2.0, 0.0), "vehicle.inertia_kgm2[2]", "must be a finite number > 0, got 0.0"),
    ("vehicle", "torque_max_nm", (1.0, -1.0, 1.0), "vehicle.torque_max_nm[1]", "must be a finite number > 0, got -1.0"),
    ("vehicle", "thrust_max_n", INF, "vehicle.thrust_max_n", "must be a finite number > 0, got inf"),
    ("vehicle", "mixer", None, "vehicle.mixer", "must be a mixer section, got None"),
    ("attitude.ladrc", "settle_time_s", (0.5, 0.5, 0.0), "attitude.ladrc.settle_time_s[2]",
     "must be a finite number > 0, got 0.0"),
    ("attitude.ladrc", "k_eso", 0.0, "attitude.ladrc.k_eso", "must be a finite number > 0, got 0.0"),
    ("attitude.ladrc", "observer", "kalman", "attitude.ladrc.observer", "must be one of ['angle', 'rate'], got 'kalman'"),
    ("attitude.backstepping", "k1", (1.0, 1.0), "attitude.backstepping.k1",
     "must be a list of 3 numbers (roll, pitch, yaw), got (1.0, 1.0)"),
    ("attitude.backstepping", "k2", (0.0, 1.0, 1.0), "attitude.backstepping.k2[0]", "must be a finite number > 0, got 0.0"),
    ("attitude.backstepping", "k3", (1.0, 1.0, -1.0), "attitude.backstepping.k3[2]",
     "must be a finite number > 0, got -1.0"),
    ("attitude", "law", "pid", "attitude.law", "must be one of ['ladrc', 'backstepping', 'backstepping-sound'], got 'pid'"),
    ("attitude", "observer_input", "x", "attitude.observer_input", "must be one of ['motors', 'command'], got 'x'"),
    ("network", "neurons", 0, "network.neurons", "must be an integer >= 1, got 0"),
    ("network", "neurons", 1.5, "network.neurons", "must be an integer >= 1, got 1.5"),
    ("network", "kernel", "laplace", "network.kernel", "must be one of ['gaussian', 'cosine'], got 'laplace'"),
    ("network", "width", 0.0, "network.width", "must be a finite number > 0, got 0.0"),
    ("network", "kappa", 0.0, "network.kappa", "must be a finite number > 0, got 0.0"),
    ("network", "input_scale", (1.0, 1.0), "network.input_scale",
     "must be a list of 3 numbers (roll, pitch, yaw), got (1.0, 1.0)"),
    ("network", "q", NAN, "network.q", "must be a finite number, got nan"),
    ("network", "q", -0.1, "network.q", "must be in [0, 1], got -0.1"),
    ("network", "q", 1.1, "network.q", "must be in [0, 1], got 1.1"),
    ("network", "nu", NAN, "network.nu", "must be a finite number, got nan"),
    ("network", "nu", 0.0, "network.nu", "must be in (0, 1], got 0.0"),
    ("network", "nu", 1.1, "network.nu", "must be in (0, 1], got 1.1"),
    ("network", "step", -0.1, "network.step", "must be >= 0, got -0.1"),
    ("network", "step_frac", NAN, "network.step_frac", "must be a finite number, got nan"),
    ("network", "step_frac", -1.0, "network.step_frac", "must be >= 0, got -1.0"),
    ("network", "classical_step", -1.0, "network.classical_step", "must be >= 0, got -1.0"),
    ("network", "weight_floor", -1e-3, "network.weight_floor", "must be >= 0, got -0.001"),
    ("network", "negative_weights", "complex", "network.negative_weights",
     "must be one of ['real-part', 'abs', 'sign'], got 'complex'"),
    ("network", "fusion", "mix", "network.fusion", "must be one of ['residual', 'blend', 'off'], got 'mix'"),
    ("network", "blend_lambda", NAN, "network.blend_lambda", "must be a finite number, got nan"),
    ("network", "blend_lambda", -0.1, "network.blend_lambda", "must be in [0, 1], got -0.1"),
    ("network", "blend_lambda", 1.1, "network.blend_lambda", "must be in [0, 1], got 1.1"),
    ("network", "online", 1, "network.online", "must be true or false, got 1"),
    ("network", "deriv_cutoff_hz", 0.0, "network.deriv_cutoff_hz", "must be a finite number > 0, got 0.0"),
    ("network", "gamma_limit", 0.0, "network.gamma_limit", "must be a finite number > 0, got 0.0"),
    ("network", "weight_limit", 0.0, "network.weight_limit", "must be a finite number > 0, got 0.0"),
    ("network", "model_file", 3, "network.model_file", "must be a path string or null, got 3"),
    ("position", "kp_pos", (1.0,), "position.kp_pos", "must be [horizontal, vertical], got (1.0,)"),
    ("position", "kp_vel", "ab", "position.kp_vel", "must be [horizontal, vertical], got 'ab'"),
    ("position", "kp_vel", (1.0, NAN), "position.kp_vel[1]", "must be a finite number, got nan"),
    ("position", "ki_vel", (-1.0, 0.0), "position.ki_vel[0]", "must be >= 0, got -1.0"),
    ("position", "vel_max_xy_mps", 0.0, "position.vel_max_xy_mps", "must be a finite number > 0, got 0.0"),
    ("position", "vel_max_z_mps", 0.0, "position.vel_max_z_mps", "must be a finite number > 0, got 0.0"),
    ("position", "accel_max_xy_mps2", 0.0, "position.accel_max_xy_mps2", "must be a finite number > 0, got 0.0"),
    ("position", "integ_max_xy_mps2", 0.0, "position.integ_max_xy_mps2", "must be a finite number > 0, got 0.0"),
    ("position", "integ_max_z_mps2", 0.0, "position.integ_max_z_mps2", "must be a finite number > 0, got 0.0"),
    ("position", "thrust_max_n", 0.0, "position.thrust_max_n", "must be a finite number > 0, got 0.0"),
    ("position", "tilt_max_rad", 0.0, "position.tilt_max_rad", "must be a finite number > 0, got 0.0"),
    ("position", "tilt_max_rad", math.pi / 2, "position.tilt_max_rad", f"must be < pi/2, got {math.pi / 2!r}"),
    ("position", "thrust_min_n", NAN, "position.thrust_min_n", "must be a finite number, got nan"),
    ("position", "thrust_min_n", -1.0, "position.thrust_min_n", "must be >= 0 and < position.thrust_max_n"),
    ("position", "thrust_min_n", 480.0, "position.thrust_min_n", "must be >= 0 and < position.thrust_max_n"),
    ("mission", "waypoints_ned", (), "mission.waypoints_ned", "must be a non-empty list of [n, e, d]"),
    ("mission", "waypoints_ned", "x", "mission.waypoints_ned", "must be a non-empty list of [n, e, d]"),
    ("mission", "waypoints_ned", ((0.0, 0.0),), "mission.waypoints_ned[0]", "must be [n, e, d], got (0.0, 0.0)"),
    ("mission", "waypoints_ned", ((0, 0, -1), "abc"), "mission.waypoints_ned[1]", "must be [n, e, d], got 'abc'"),
    ("mission", "waypoints_ned", ((0, 0, -1), (0, NAN, -1)), "mission.waypoints_ned[1][1]",
     "must be a finite number, got nan"),
    ("mission", "waypoints_ned", ((0, 0, 0.0),), "mission.waypoints_ned[0]", "down must be < 0 (above ground)"),
    ("mission", "takeoff_speed_mps", 0.0, "mission.takeoff_speed_mps", "must be a finite number > 0, got 0.0"),
    ("mission", "cruise_speed_mps", 0.0, "mission.cruise_speed_mps", "must be a finite number > 0, got 0.0"),
    ("mission", "land_speed_mps", 0.0, "mission.land_speed_mps", "must be a finite number > 0, got 0.0"),
    ("mission", "hold_s", NAN, "mission.hold_s", "must be a finite number, got nan"),
    ("mission", "hold_s", -1.0, "mission.hold_s", "must be >= 0, got -1.0"),
    ("mission", "yaw_rad", INF, "mission.yaw_rad", "must be a finite number, got inf"),
]


@pytest.mark.parametrize("section, field, value, key, problem", REFUSED)
def test_each_check_refuses_with_its_key_and_reason(section, field, value, key, problem):
    with pytest.raises(ValueError) as e:
        dataclasses.replace(_section(section), **{field: value})
    assert str(e.value) == f"config key '{key}': {problem}"


ACCEPTED = [
    ("vehicle.mixer", "idle_speed_fraction", 0.0), ("vehicle.mixer", "output_range", [1000.0, 1000.5]),
    ("vehicle", "payload_kg", 0.0), ("vehicle", "inertia_kgm2", [1e-9, 1.0, 2]),
    ("network", "neurons", 1), ("network", "q", 0.0), ("network", "q", 1.0), ("network", "nu", 1.0),
    ("network", "nu", 1e-9), ("network", "step", 0.0), ("network", "step_frac", 0.0),
    ("network", "classical_step", 0.0), ("network", "weight_floor", 0.0), ("network", "blend_lambda", 0.0),
    ("network", "blend_lambda", 1.0), ("network", "online", False), ("network", "model_file", "m.json"),
    ("network", "fusion", "off"), ("network", "kernel", "cosine"), ("network", "negative_weights", "real-part"),
    ("position", "ki_vel", (0.0, 0.0)), ("position", "kp_pos", [0, 1]), ("position", "thrust_min_n", 0.0),
    ("position", "thrust_min_n", 479.9), ("position", "tilt_max_rad", 1.5707),
    ("mission", "hold_s", 0.0), ("mission", "waypoints_ned", [[0, 0, -1e-9]]),
    ("attitude", "law", "backstepping-sound"), ("attitude", "observer_input", "command"),
    ("attitude.ladrc", "observer", "rate"),
]


@pytest.mark.parametrize("section, field, value", ACCEPTED)
def test_each_range_end_that_is_allowed_is_accepted(section, field, value):
    assert getattr(dataclasses.replace(_section(section), **{field: value}), field) == value
