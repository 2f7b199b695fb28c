"""ESC telemetry from the motor state (pure): rpm, bus voltage, bus current, failure flags.

What a DShot/UAVCAN ESC reports to PX4 (esc_status uORB -> ESC_STATUS / ESC_INFO), derived from
the plant's motor state so that it holds for any motor model:
- shaft torque      tau_i = d_i C_m omega_i^2 + J_m domega_i/dt        (rotor drag + spin-up), N m
  (d_i = 1, or the fraction of propeller left after a ``propeller`` fault, faults.py);
- phase current     I_ph = tau/K_t, K_t = 60/(2 pi KV)                  (BLDC: N m/A = V s/rad), A;
- bus power         P_i = tau_i omega_i + R_w I_ph^2                     (shaft + winding loss), W;
- bus current       I_i = P_i/V + I_0                                     (I_0 no-load current), A;
- pack voltage      V = V_0 - R_b sum I_i, solved with the above in closed form:
                    V^2 - (V_0 - 4 R_b I_0) V + R_b sum P_i = 0 (the larger root).
Negative power (braking a rotor down) is regenerated: the current is then negative.
Failure flags (MAVLink ESC_FAILURE_FLAGS): MOTOR_STUCK when the ESC is driven (armed) but the
rotor is below half its idle speed (an ESC sees a stall / desync); nothing else is modelled.
Noise: white, seeded, drawn only when a sample is taken (its own stream: flying with or without
the ESC streams leaves the physics and the other sensors' draws unchanged).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
ESC_FAILURE_MOTOR_STUCK = 32          # MAVLink ESC_FAILURE_FLAGS bit


@dataclass(frozen=True)
class EscSample:
    """One telemetry sample of the four ESCs (SI, motors 1..4)."""

    rpm: tuple               # rotor speed, rev/min (noisy)
    voltage_v: tuple         # bus voltage at each ESC, V (noisy)
    current_a: tuple         # bus current of each ESC, A (noisy; < 0 while braking)
    failure_flags: tuple     # ESC_FAILURE_FLAGS bitmask per ESC


def torque_constant_nm_a(kv_rpm_per_v: float) -> float:
    """K_t = 60/(2 pi KV), N m/A (equal to the back-EMF constant in V s/rad)."""
    return 1.0 / (kv_rpm_per_v / RAD_S_TO_RPM)


def shaft_torques_nm(omega: Sequence[float], domega: Sequence[float], drag_coeff: float,
                     drag_scale: Sequence[float], rotor_inertia: float) -> tuple:
    """tau_i = d_i C_m omega_i^2 + J_m domega_i/dt, N m (omega rad/s, domega rad/s^2)."""
    return tuple(d * drag_coeff * w * w + rotor_inertia * a
                 for w, a, d in zip(omega, domega, drag_scale))


def bus_state(omega: Sequence[float], torque_nm: Sequence[float], kt_nm_a: float,
              winding_ohm: float, no_load_a: float, pack_v: float, pack_ohm: float) -> tuple:
    """(pack voltage V, per-ESC bus currents A) for these shaft speeds and torques."""
    powers = [tq * w + winding_ohm * (tq / kt_nm_a) ** 2 for w, tq in zip(omega, torque_nm)]
    a = pack_v - len(powers) * pack_ohm * no_load_a
    disc = a * a - 4.0 * pack_ohm * sum(powers)
    v = 0.5 * (a + math.sqrt(disc)) if disc > 0.0 else 0.5 * a   # past the pack's power limit
    return v, tuple(p / v + no_load_a for p in powers)


def failure_flags(omega: Sequence[float], armed: bool, idle_rad_s: float) -> tuple:
    """MOTOR_STUCK per ESC: driven (armed) but turning below half the idle speed."""
    stuck = armed and idle_rad_s > 0.0
    return tuple(ESC_FAILURE_MOTOR_STUCK if stuck and w < 0.5 * idle_rad_s else 0 for w in omega)


class EscTelemetry:
    """Turns motor states into noisy EscSamples (airframe ``esc_*`` / ``battery_*`` constants,
    noise sigmas from the scenario's ``sensors.esc``)."""

    def __init__(self, airframe, noise, draw):
        af = airframe
        self.kt = torque_constant_nm_a(af.esc_motor_kv_rpm_per_v)
        self.c_m, self.j_m = af.drag_torque_coeff, af.rotor_inertia_kg_m2
        self.r_w, self.i_0 = af.esc_winding_resistance_ohm, af.esc_no_load_current_a
        self.v_0, self.r_b = af.battery_voltage_v, af.battery_resistance_ohm
        self.idle = af.motor_idle_rad_s
        self.noise = noise          # EscNoise (sensors.py)
        self.draw = draw            # () -> standard normal

    def sample(self, omega, domega, drag_scale, armed: bool) -> EscSample:
        tq = shaft_torques_nm(omega, domega, self.c_m, drag_scale, self.j_m)
        v, cur = bus_state(omega, tq, self.kt, self.r_w, self.i_0, self.v_0, self.r_b)
        n, d = self.noise, self.draw
        rpm = tuple(max(w * RAD_S_TO_RPM + n.rpm * d(), 0.0) if w > 0.0 else 0.0 for w in omega)
        return EscSample(rpm, tuple(v + n.voltage_v * d() for _ in cur),
                         tuple(c + n.current_a * d() for c in cur),
                         failure_flags(omega, armed, self.idle))
