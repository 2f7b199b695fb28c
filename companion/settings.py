"""Typed settings of the shell's configuration sections, one frozen dataclass per section of
companion/default.yaml (same key names; the control core's sections are companion/control/params.py).

companion/config.py validates the YAML (types, ranges, choices: it names the bad key) and builds
these ONCE per load (`CompanionConfig.link`, `.loop`, ...); the shells take them, never a dotted
key. No defaults here: every default lives in default.yaml. SI units; lists become tuples.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class InputLimits:
    """link.input_limits: inbound fields beyond these are refused and counted."""
    max_angle_rad: float        # |roll|, |pitch|, |yaw|
    max_rate_rad_s: float       # |body rate|
    max_position_m: float       # |LOCAL_POSITION_NED x, y, z|
    max_speed_m_s: float        # |LOCAL_POSITION_NED vx, vy, vz|
    max_time_jump_s: float      # an ATTITUDE this far from the last needs a second to confirm it


@dataclass(frozen=True)
class LinkSettings:
    """link: the MAVLink connection, ids, command protocol and timeouts (s, wall unless noted)."""
    connection: str             # pymavlink-style connection string
    system_id: int
    component_id: int
    target_system: int
    target_component: int
    heartbeat_hz: float
    command_timeout_s: float
    command_retries: int
    connect_timeout_s: float
    sample_timeout_s: float
    link_loss_s: float
    max_sample_age_s: float
    input_limits: InputLimits
    offboard_prestream_s: float  # vehicle s
    stream_rate_hz: float        # 0: loop.rate_hz
    signing_key: Optional[str]   # 64 hex digits or @FILE (CompanionConfig.signing_key() resolves it)
    signing_state: Optional[str]  # the signing state file (None: signing-state.json in log.dir)


@dataclass(frozen=True)
class LoopSettings:
    """loop: the control loop's rate and pacing."""
    rate_hz: float
    mode: str                   # lockstep | realtime
    spin_s: float
    deadline_fraction: float
    headroom_check_s: float
    lockstep_spin_s: float


@dataclass(frozen=True)
class OutputSettings:
    """output: what the companion sends the autopilot."""
    mode: str                              # torque | rates | attitude
    rate_loop_tau_s: tuple                 # (roll, pitch, yaw), s
    rate_max_rad_s: tuple                  # (roll, pitch, yaw), rad/s


@dataclass(frozen=True)
class HoverStepSettings:
    """flight.hover_step: the short test mission."""
    altitude_m: float
    step_ned: tuple             # (north, east, down), m
    hold_s: float
    speed_mps: float


@dataclass(frozen=True)
class FlightSettings:
    """flight: the mission and who arms."""
    mission: str                # paper | hover-step
    duration_s: float           # vehicle s; 0 = when the mission is done
    autonomous: str             # always | sitl | never
    disarm_timeout_s: float     # vehicle s
    on_start_in_air: str        # land | hold: what a companion started over an airborne vehicle does
    hover_step: HoverStepSettings


@dataclass(frozen=True)
class RotationSettings:
    """log.rotation: flight-log bounds (0 = that bound off)."""
    max_total_mb: float
    max_age_days: float
    min_free_mb: float
    keep_newest: int


@dataclass(frozen=True)
class LogSettings:
    """log: where and how the MCAP flight logs are written."""
    dir: str
    flush_interval_s: float
    max_mb: float                  # one flight log at most this, MB (0: no bound); then it stops
    rotation: RotationSettings


@dataclass(frozen=True)
class HealthSettings:
    """health: the health state machine's timing (wall s)."""
    period_s: float
    deadline_miss_fraction: float
    window_s: float
    clear_s: float


@dataclass(frozen=True)
class SensorNoise:
    """evaluate.sensor_noise: 1-sigma white noise per sample a seed draws."""
    attitude_rad: float
    gyro_rad_s: float
    accel_m_s2: float
    pos_m: float
    vel_m_s: float


@dataclass(frozen=True)
class EnvelopeSettings:
    """evaluate.envelope: the loss-of-effectiveness sweep."""
    alpha_step: float
    motor_sets: tuple           # ("1", "2,3"): motor numbers per fault case
    payloads_kg: tuple
    fault_t_s: float            # plant s


@dataclass(frozen=True)
class EvaluateSettings:
    """evaluate: seeded campaigns (not used by a flight)."""
    scenarios: tuple
    controllers: tuple
    seeds: int
    workers: int                # 0 = os.cpu_count()
    out_dir: str
    start_spread_m: float
    start_spread_yaw_deg: float
    sensor_noise: SensorNoise
    trace_hz: float
    envelope: EnvelopeSettings
