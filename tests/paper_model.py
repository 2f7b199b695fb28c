"""The paper's plant (Hua et al., CMES 2024, Eqs. 1-3 and Table 1 as printed): the switch settings
of airframe.yaml that turn every issue-19 term off. Tests of the paper's equations use these."""
from sitl_plant.airframe import load_airframe
from sitl_plant.scenario import PAPER_PLANT

PAPER_MODEL = PAPER_PLANT["airframe"]     # what a scenario's `plant_model: paper` sets

# the keys a hand-written airframe mapping needs besides Table 1's, with the paper's switches
PAPER_EXTRA_KEYS = {**PAPER_MODEL, "motor_torque_limit_nm": 1e9, "motor_brake_torque_nm": 1e9,
                    "rotor_radius_m": 0.381, "rotor_h_force_ratio": 0.0, "rotor_solidity_lift_slope": 0.0, "body_drag_area_m2": [0.0, 0.0, 0.0],
                    "air_density_kg_m3": 1.225,
                    # ESC telemetry and ground contact (spring legs: the tests of hand-written airframes
                    # were written with them)
                    "esc_motor_kv_rpm_per_v": 100.0, "esc_winding_resistance_ohm": 0.05,
                    "esc_no_load_current_a": 0.5, "battery_voltage_v": 44.4, "battery_resistance_ohm": 0.02,
                    "ground_contact": "spring_damper", "landing_gear_half_track_m": 0.35,
                    "landing_gear_height_m": 0.45, "leg_stiffness_n_m": 10000.0, "leg_damping_n_s_m": 150.0,
                    "ground_friction_coeff": 0.6, "hard_landing_speed_m_s": 1.5}


def paper_airframe(**overrides):
    """airframe.yaml with the paper's switches (plus any other overrides)."""
    return load_airframe(overrides={**PAPER_MODEL, **overrides})
