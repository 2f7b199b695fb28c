"""With ground_contact: rigid and sensors model: ideal the plant is bit-identical to the model
before issue 19 (items 4-6): a fixed input sequence (climb, a gain fault, spraying, descent,
touchdown, rest) stepped through Vehicle, every state and measurement float hashed.
EXPECTED was recorded by running this same sequence on main (commit 4b4ce66) before the change."""
import hashlib

from sitl_plant.airframe import load_airframe
from sitl_plant.scenario import scenario_from_mapping
from sitl_plant.vehicle import Vehicle
from paper_model import PAPER_MODEL

EXPECTED = "a4712bcb52b51223894405d1c97659406fec7b83ec9f7794547eeaf78940ef08"
NOISE = {"seed": 5, "noise": {"attitude_rad": 0.002, "gyro_rad_s": 0.01, "accel_m_s2": 0.05,
                              "pos_m": 0.02, "vel_m_s": 0.01}, "bias": {"gyro_rad_s": 0.001}}


def digest(af, sensors):
    sc = scenario_from_mapping({
        "payload": {"liquid_kg": 8.0, "spray_rate_kg_s": 0.5, "spray_start_s": 1.0},
        "faults": [{"t": 2.0, "motors": [2], "kind": "gain", "magnitude": 0.8}],
        "sensors": sensors})
    v = Vehicle(af, sc, seed=3)
    h = af.hover_throttle(v.total_mass)
    v.set_armed(True)
    parts, landed_at = [], None
    for i in range(1500):
        t = i * 0.004
        s = 0.0 if t < 0.2 else h + 0.08 if t < 1.7 else h - 0.03 if t < 2.5 else h - 0.12
        d = 0.01 * ((i // 5) % 5 - 2)
        v.set_throttle([s + d, s - d, s, s])
        v.advance(0.004)
        st, m = v.state, v.measure()
        vals = (list(st.pos_ned) + list(st.vel_ned) + list(st.quat) + list(st.rates_frd)
                + list(st.omega_motor) + list(st.slosh) + list(st.accel_frd) + list(v.thrusts_n)
                + list(m.quat) + [m.roll, m.pitch, m.yaw] + list(m.rates_frd) + list(m.accel_frd)
                + list(m.pos_ned) + list(m.vel_ned) + [float(v.landed), v.total_mass])
        parts.append(",".join(float(x).hex() for x in vals))
        if v.landed and t > 2.5 and landed_at is None:
            landed_at = t
    return hashlib.sha256("\n".join(parts).encode()).hexdigest(), landed_at


def test_rigid_ground_and_ideal_sensors_are_bit_identical_to_the_model_before():
    got, landed_at = digest(load_airframe(overrides={"ground_contact": "rigid", **PAPER_MODEL}),
                            {**NOISE, "model": "ideal"})
    assert landed_at is not None          # the sequence does touch down (3.39 s)
    assert got == EXPECTED


def test_the_new_defaults_do_change_it():
    assert digest(load_airframe(), NOISE)[0] != EXPECTED
