"""The paper's plant (Hua et al., CMES 2024, Eqs. 1-3 and Table 1 as printed): the switch settings
of airframe.yaml that turn every issue-19 term off. Tests of the paper's equations use these."""
from sitl_plant.airframe import load_airframe

PAPER_MODEL = {"motor_model": "first_order", "aerodynamics": False}

# the keys a hand-written airframe mapping needs besides Table 1's, with the paper's switches
PAPER_EXTRA_KEYS = {**PAPER_MODEL, "motor_torque_limit_nm": 1e9, "motor_brake_torque_nm": 1e9,
                    "rotor_radius_m": 0.381, "rotor_h_force_ratio": 0.0, "rotor_solidity_lift_slope": 0.0, "body_drag_area_m2": [0.0, 0.0, 0.0],
                    "air_density_kg_m3": 1.225}


def paper_airframe(**overrides):
    """airframe.yaml with the paper's switches (plus any other overrides)."""
    return load_airframe(overrides={**PAPER_MODEL, **overrides})
