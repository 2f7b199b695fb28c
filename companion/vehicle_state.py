"""What the companion knows of the vehicle at one tick: `StateSample`, and the autopilot's mode
names. Nothing beneath it but the standard library, so that the pure cores (the tick, the
sequences, the metrics) can take a sample without depending on the socket layer (companion/link.py
builds the samples; docs/architecture.md "Tick contract")."""
from __future__ import annotations

import math

# PX4 main modes (custom_mode = main << 16 | sub << 24), docs/architecture.md "Mode packing".
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                  7: "STABILIZED"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
PX4_MAIN_OFFBOARD = 6

# MAV_LANDED_STATE (common.xml), as EXTENDED_SYS_STATE.landed_state carries it
MAV_LANDED_STATE_UNDEFINED, MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 0, 1, 2
MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 3, 4

# PX4's highest main mode (9 TERMINATION) and AUTO sub mode (10 VTOL_TAKEOFF): beyond them a
# HEARTBEAT's custom_mode is not PX4's and is refused.
PX4_MAIN_MAX, PX4_SUB_MAX = 9, 10


def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple:
    """Unit quaternion [w, x, y, z] body -> NED -> ZYX Euler (roll, pitch, yaw) rad, as PX4's
    matrix::Eulerf (pitch clamped to +-pi/2 at the gimbal-lock edge)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class StateSample:
    """One autopilot state sample, closed by the sample message (ATTITUDE or ATTITUDE_QUATERNION:
    CompanionLink.sample_msg_id; plain floats, SI units).

    t_s: vehicle time since boot of the sample message (s); euler (roll, pitch, yaw) rad;
    rates_frd (p, q, r) rad/s; quat_wxyz; pos_ned m / vel_ned m/s from the latest
    LOCAL_POSITION_NED (pos_t_s its time); motors: latest ACTUATOR_OUTPUT_STATUS outputs
    (motors_t_s its time, s; NaN before the first);
    armed, main_mode, sub_mode, system_status from the latest autopilot HEARTBEAT;
    landed_state MAV_LANDED_STATE; rx_ns: monotonic arrival time of the sample message.
    """
    __slots__ = ("seq", "t_ms", "t_s", "euler", "rates_frd", "quat_wxyz", "pos_ned", "vel_ned",
                 "pos_t_s", "motors", "motors_t_s", "armed", "main_mode", "sub_mode", "system_status",
                 "landed_state", "rx_ns")

    def __init__(self, **kw):
        for k in self.__slots__:
            setattr(self, k, kw[k])

    @property
    def offboard(self) -> bool:
        return self.main_mode == PX4_MAIN_OFFBOARD

    @property
    def landed(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_ON_GROUND

    @property
    def landed_flag(self):
        """True on the ground, False in the air (taking off, flying, landing), None while the
        autopilot has not said (MAV_LANDED_STATE_UNDEFINED or no EXTENDED_SYS_STATE yet)."""
        ls = self.landed_state
        if ls == MAV_LANDED_STATE_UNDEFINED:
            return None
        return ls == MAV_LANDED_STATE_ON_GROUND


def mode_name(main_mode: int, sub_mode: int) -> str:
    name = PX4_MAIN_MODES.get(main_mode, f"MODE{main_mode}")
    if main_mode == 4:
        name += "." + PX4_AUTO_SUB_MODES.get(sub_mode, str(sub_mode))
    return name
