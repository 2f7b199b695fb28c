"""PX4 flight modes: custom_mode packing, HEARTBEAT base_mode flags, and the mode/arming state machine.

PX4 packs its mode into HEARTBEAT.custom_mode as ``(main_mode << 16) | (sub_mode << 24)``
(px4_custom_mode.h, union {uint16 reserved; uint8 main_mode; uint8 sub_mode}).
base_mode follows PX4's mavlink HEARTBEAT stream: CUSTOM_MODE_ENABLED always, SAFETY_ARMED when
armed, MANUAL_INPUT when the mode takes stick input, STABILIZE when attitude is controlled,
AUTO|GUIDED|STABILIZE for AUTO modes.

The plant has no RC. Behaviour of each mode (what ``behaviour()`` returns):
  OFFBOARD          -> "offboard": the companion's setpoints drive the mixer / attitude controller
  AUTO.LAND         -> "land": level, descend at the land speed, disarm on ground
  other AUTO modes  -> "loiter": hold the position where the mode was entered
  MANUAL/ALTCTL/POSCTL/STABILIZED/ACRO -> "level": hold level and yaw, hold hover thrust
"""
from __future__ import annotations

from dataclasses import dataclass

# PX4_CUSTOM_MAIN_MODE
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
# PX4_CUSTOM_SUB_MODE_AUTO
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
AUTO_SUB_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}

# MAV_MODE_FLAG
FLAG_CUSTOM_MODE_ENABLED = 1
FLAG_AUTO_ENABLED = 4
FLAG_GUIDED_ENABLED = 8
FLAG_STABILIZE_ENABLED = 16
FLAG_MANUAL_INPUT_ENABLED = 64
FLAG_SAFETY_ARMED = 128

# MAV_RESULT
RESULT_ACCEPTED, RESULT_TEMPORARILY_REJECTED, RESULT_DENIED, RESULT_UNSUPPORTED, RESULT_FAILED = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class FlightMode:
    """A PX4 mode: main mode and sub mode (sub is 0 except for AUTO)."""

    main: int
    sub: int = 0

    @property
    def custom_mode(self) -> int:
        return pack_custom_mode(self.main, self.sub)

    @property
    def name(self) -> str:
        if self.main == MAIN_AUTO:
            return "AUTO." + AUTO_SUB_NAMES.get(self.sub, str(self.sub))
        return MAIN_NAMES.get(self.main, str(self.main))

    def behaviour(self) -> str:
        """'offboard' | 'land' | 'loiter' | 'level' (see module docstring)."""
        if self.main == MAIN_OFFBOARD:
            return "offboard"
        if self.main == MAIN_AUTO:
            return "land" if self.sub == SUB_LAND else "loiter"
        return "level"


OFFBOARD = FlightMode(MAIN_OFFBOARD)
AUTO_LAND = FlightMode(MAIN_AUTO, SUB_LAND)
AUTO_LOITER = FlightMode(MAIN_AUTO, SUB_LOITER)
POSCTL = FlightMode(MAIN_POSCTL)
BOOT_MODE = POSCTL  # what PX4 multicopters come up in


def pack_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode = (main << 16) | (sub << 24)."""
    return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)


def unpack_custom_mode(custom_mode: int) -> FlightMode:
    return FlightMode((int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF)


def mode_from_set_mode(base_mode: float, main: float, sub: float) -> FlightMode | None:
    """MAV_CMD_DO_SET_MODE params 1..3 -> a known FlightMode, or None if not a valid PX4 mode."""
    try:
        b, m, s = int(base_mode), int(main), int(sub)
    except (ValueError, OverflowError):  # NaN / inf
        return None
    if not b & FLAG_CUSTOM_MODE_ENABLED or m not in MAIN_NAMES:
        return None
    if m == MAIN_AUTO:
        if s not in AUTO_SUB_NAMES:
            return None
        return FlightMode(m, s)
    return FlightMode(m, 0)


def base_mode_flags(mode: FlightMode, armed: bool, offboard_attitude: bool = False) -> int:
    """HEARTBEAT.base_mode as PX4 sets it for ``mode`` (offboard_attitude: attitude/rate setpoints)."""
    flags = FLAG_CUSTOM_MODE_ENABLED
    if armed:
        flags |= FLAG_SAFETY_ARMED
    if mode.main in (MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_STABILIZED):
        flags |= FLAG_MANUAL_INPUT_ENABLED | FLAG_STABILIZE_ENABLED
    elif mode.main == MAIN_ACRO:
        flags |= FLAG_MANUAL_INPUT_ENABLED
    elif mode.main == MAIN_AUTO:
        flags |= FLAG_AUTO_ENABLED | FLAG_GUIDED_ENABLED | FLAG_STABILIZE_ENABLED
    elif mode.main == MAIN_OFFBOARD and offboard_attitude:
        flags |= FLAG_STABILIZE_ENABLED
    return flags


class ModeStateMachine:
    """Mode, arming and failsafe state (PX4 commander, reduced). Pure: callers pass the facts.

    ``failsafe`` is set by the offboard-loss failsafe; it forces AUTO.LAND and stays latched until
    the vehicle is disarmed. Setpoints coming back never resume OFFBOARD; a new DO_SET_MODE does.
    """

    def __init__(self, mode: FlightMode = BOOT_MODE):
        self.mode = mode
        self.armed = False
        self.failsafe = False
        self.airborne_since_arming = False

    def request_mode(self, mode: FlightMode, offboard_signal_ok: bool) -> tuple[int, str]:
        """DO_SET_MODE. PX4 rejects OFFBOARD while the offboard signal is lost, i.e. no valid
        setpoint younger than COM_OF_LOSS_T (TEMPORARILY_REJECTED); one setpoint is enough."""
        if mode.main == MAIN_OFFBOARD and not offboard_signal_ok:
            return RESULT_TEMPORARILY_REJECTED, "Switching to Offboard is currently not available"
        if self.failsafe and self.armed and mode != AUTO_LAND:
            if mode.main == MAIN_OFFBOARD:
                self.failsafe = False  # an explicit re-selection by the user ends the failsafe
            else:
                return RESULT_TEMPORARILY_REJECTED, "Failsafe active: landing"
        self.mode = mode
        return RESULT_ACCEPTED, ""

    def request_arm(self, arm: bool, force: bool, landed: bool, offboard_signal_ok: bool) -> tuple[int, str]:
        """COMPONENT_ARM_DISARM. Arming needs: landed, a usable mode; disarm in air needs force."""
        if arm:
            if self.armed:
                return RESULT_ACCEPTED, ""
            if not force:
                reason = self.arming_denied(landed, offboard_signal_ok)
                if reason:
                    return RESULT_TEMPORARILY_REJECTED, reason
            self.armed = True
            self.airborne_since_arming = not landed
            return RESULT_ACCEPTED, "Armed"
        if not self.armed:
            return RESULT_ACCEPTED, ""
        if not landed and not force:
            return RESULT_TEMPORARILY_REJECTED, "Disarming denied: not landed"
        self.disarm()
        return RESULT_ACCEPTED, "Disarmed"

    def arming_denied(self, landed: bool, offboard_signal_ok: bool) -> str:
        """PX4's pre-arm checks as far as the plant has them: '' when arming would be accepted,
        else the reason. Also drives SYS_STATUS's PREARM_CHECK health bit."""
        if not landed:
            return "Arming denied: vehicle not landed"
        if self.mode.main == MAIN_OFFBOARD and not offboard_signal_ok:
            return "Arming denied: no offboard signal"
        if self.failsafe:
            return "Arming denied: failsafe active"
        return ""

    def disarm(self) -> None:
        self.armed = False
        self.failsafe = False
        self.airborne_since_arming = False

    def enter_failsafe(self) -> None:
        """Offboard loss: land (PX4 COM_OBL_ACT = Land; with no position aid: level descent)."""
        self.failsafe = True
        self.mode = AUTO_LAND
