"""With every issue-19 switch set to the paper's model (tests/paper_model.py), the plant is main's
plant bit for bit: the same inputs give the same states, float for float.

The digests were recorded by running this file's `trajectory_digest` on main's code (before the
torque-limited motor and the aerodynamics existed) with main's airframe.yaml."""
import hashlib
import math

import pytest
from paper_model import paper_airframe

from sitl_plant.scenario import scenario_from_mapping
from sitl_plant.vehicle import Vehicle


def trajectory_digest(af, scenario_data, steps=1500):
    """sha256 of float.hex() of the state every 50 steps under a fixed throttle/fault sequence."""
    v = Vehicle(af, scenario_from_mapping(scenario_data), seed=3)
    v.set_armed(True)
    s0 = af.hover_throttle(v.total_mass)
    h = hashlib.sha256()
    for i in range(steps):
        if i % 4 == 0:
            a, b, c = 0.03 * math.sin(0.011 * i), 0.02 * math.cos(0.007 * i), 0.04 * math.sin(0.003 * i)
            v.set_throttle([s0 - a + b + c, s0 + a - b + c, s0 + a + b - c, s0 - a - b - c])
        if i == 700:
            v.inject_fault(1, "loe", 0.7)
        v.advance(0.001 if i % 3 else 0.0025)
        if i % 50 == 0:
            st = v.state
            for part in (st.pos_ned, st.vel_ned, st.quat, st.rates_frd, st.omega_motor, st.slosh, st.accel_frd):
                h.update("".join(float(x).hex() for x in part).encode())
    return h.hexdigest()


CASES = {
    "empty": ({"initial": {"pos_ned": [0, 0, -20]}},
              "841fd9e3a01284ec89918ae183e796f604cba402a6e7991e6cdf52132ccc2142"),
    "liquid_faults": ({"initial": {"pos_ned": [0, 0, -20]},
                       "payload": {"liquid_kg": 8.0, "spray_rate_kg_s": 0.04},
                       "faults": [{"t": 0.5, "motors": [2, 3], "kind": "gain", "magnitude": 0.8},
                                  {"t": 1.0, "motors": [2, 3], "kind": "bias", "magnitude": 0.1}]},
                      "1a4d622a154c87b79a325667c5d0876b2d90ee117149ffa0f541b8ecabbea3fb"),
    "takeoff": ({"payload": {"liquid_kg": 3.0}},
                "8d2c9460a0181d643c17d50edfe2e22135cead207e967bc39f0374d47794934b"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_paper_switches_reproduce_main_bit_for_bit(case):
    data, want = CASES[case]
    assert trajectory_digest(paper_airframe(), data) == want


def test_the_default_plant_is_not_the_paper_model():
    # the digest can tell the models apart (the test above could not pass by accident)
    from sitl_plant.airframe import load_airframe
    data, want = CASES["empty"]
    assert trajectory_digest(load_airframe(), data) != want
    assert trajectory_digest(paper_airframe(motor_model="torque_limited"), data) != want
    assert trajectory_digest(paper_airframe(aerodynamics=True), data) != want
