"""Inbound MAVLink decoded and validated (pure: no socket, thread or clock; docs/companion.md
"Inbound validation").

Every value from the wire is hostile until checked here. The `check_*` functions take one
message (any object with the MAVLink field names) and return its validated values or a
`Rejected(kind, detail)`; `StateDecoder` keeps the latest accepted value of each message and
closes a `StateSample` at each sample message (ATTITUDE or ATTITUDE_QUATERNION), counting the
refused ones by kind (REJECT_KINDS) and queueing `LinkEvent`s for the flight log. Arrival times
come in as arguments (rx_ns, monotonic ns) from the link's shell (companion/link.py).

Bounds are plain comparisons `-a <= x <= a`: each is False for NaN, so a NaN fails every range
test, and +-inf fails it as any value beyond the bound does.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Mapping, NamedTuple

from companion.control.output import euler_to_quat as quat_from_euler
from companion.mav import mavlink
from companion.vehicle_state import PX4_MAIN_MAX, PX4_SUB_MAX, StateSample, euler_from_quat, mode_name

# what StateDecoder.rejected counts (docs/companion.md "Inbound validation")
REJECT_KINDS = ("attitude_value", "attitude_time", "quaternion", "position_value", "position_time",
                "actuator_value", "landed_state", "heartbeat", "statustext", "ack_not_ours",
                "handler_error")
_CONTROL_CHARS = {c: "?" for c in list(range(0x20)) + [0x7F]}

# MAV_SEVERITY -> flight-log level
STATUSTEXT_LEVELS = {0: "FATAL", 1: "FATAL", 2: "FATAL", 3: "ERROR", 4: "WARNING", 5: "INFO",
                     6: "INFO", 7: "DEBUG"}
STATUSTEXT_MAX_CHARS = 50          # STATUSTEXT.text is char[50]
ACTUATOR_OUTPUT_MAX = 1e5          # ACTUATOR_OUTPUT_STATUS outputs beyond this are not outputs
QUAT_NORM2_MIN, QUAT_NORM2_MAX = 0.98, 1.02     # |q|^2 within ~1 % of 1


@dataclass(frozen=True)
class InputLimits:
    """The sanity bounds of inbound fields (config `link.input_limits`, companion/default.yaml):
    angles rad, body rates rad/s, position m, speed m/s, the sample time's largest step ms."""
    max_angle: float
    max_rate: float
    max_pos: float
    max_speed: float
    max_jump_ms: float

    @classmethod
    def from_mapping(cls, limits: Mapping) -> "InputLimits":
        """From the `link.input_limits` section (its keys, seconds for the time jump)."""
        return cls(float(limits["max_angle_rad"]), float(limits["max_rate_rad_s"]),
                   float(limits["max_position_m"]), float(limits["max_speed_m_s"]),
                   float(limits["max_time_jump_s"]) * 1e3)


@dataclass(frozen=True)
class LinkEvent:
    """Something to record in the flight log: level INFO/WARNING/ERROR/FATAL, text, vehicle time."""
    t_s: float
    level: str
    text: str


class Rejected(NamedTuple):
    """A refused message: kind (one of REJECT_KINDS) and what was wrong with it."""
    kind: str
    detail: str


class Heartbeat(NamedTuple):
    """The autopilot's state as its HEARTBEAT says it (PX4 custom_mode unpacked)."""
    armed: bool
    main_mode: int
    sub_mode: int
    system_status: int


NO_HEARTBEAT = Heartbeat(False, 0, 0, 0)     # before the first: disarmed, no mode, MAV_STATE_UNINIT


# --------------------------------------------------------------------------- pure checks
def check_rates(p: float, q: float, r: float, lim: InputLimits):
    """Body rates (p, q, r) rad/s within +-max_rate -> the tuple, else Rejected."""
    w = lim.max_rate
    if not (-w <= p <= w and -w <= q <= w and -w <= r <= w):
        return Rejected("attitude_value", f"rates {p!r}, {q!r}, {r!r} rad/s")
    return p, q, r


def check_attitude(m, lim: InputLimits):
    """ATTITUDE -> ((roll, pitch, yaw) rad, (p, q, r) rad/s) within the limits, else Rejected."""
    roll, pitch, yaw = m.roll, m.pitch, m.yaw
    a = lim.max_angle
    if not (-a <= roll <= a and -a <= pitch <= a and -a <= yaw <= a):
        return Rejected("attitude_value", f"angles {roll!r}, {pitch!r}, {yaw!r} rad")
    rates = check_rates(m.rollspeed, m.pitchspeed, m.yawspeed, lim)
    if type(rates) is Rejected:
        return rates
    return (roll, pitch, yaw), rates


def check_quaternion(m):
    """ATTITUDE_QUATERNION's q1..q4 (w, x, y, z) -> (the quaternion as sent, |q|^2) when |q| is
    within 1 % of 1, else Rejected."""
    q1, q2, q3, q4 = m.q1, m.q2, m.q3, m.q4
    n2 = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4
    if not QUAT_NORM2_MIN <= n2 <= QUAT_NORM2_MAX:      # NaN/inf fail the test
        return Rejected("quaternion", f"|q|^2 = {n2!r}")
    return (q1, q2, q3, q4), n2


def check_position(m, lim: InputLimits, last_t_s: float):
    """LOCAL_POSITION_NED -> ((x, y, z) m, (vx, vy, vz) m/s, t_s) within the limits and not older
    than the one held (time last_t_s, s), else Rejected. A step back of more than the time-jump
    bound is a reboot and is taken."""
    x, y, z, vx, vy, vz = m.x, m.y, m.z, m.vx, m.vy, m.vz
    d, v = lim.max_pos, lim.max_speed
    if not (-d <= x <= d and -d <= y <= d and -d <= z <= d):
        return Rejected("position_value", f"position {x!r}, {y!r}, {z!r} m")
    if not (-v <= vx <= v and -v <= vy <= v and -v <= vz <= v):
        return Rejected("position_value", f"velocity {vx!r}, {vy!r}, {vz!r} m/s")
    t_s = m.time_boot_ms * 1e-3
    if t_s < last_t_s and last_t_s - t_s <= lim.max_jump_ms * 1e-3:
        # older than the one we hold (a reordered datagram)
        return Rejected("position_time", f"time_boot_ms {m.time_boot_ms} before {last_t_s * 1e3:.0f}")
    return (x, y, z), (vx, vy, vz), t_s


def check_actuators(m):
    """ACTUATOR_OUTPUT_STATUS -> (the first four outputs, time s), else Rejected."""
    out = m.actuator
    a0, a1, a2, a3 = out[0], out[1], out[2], out[3]
    b = ACTUATOR_OUTPUT_MAX
    if not (-b <= a0 <= b and -b <= a1 <= b and -b <= a2 <= b and -b <= a3 <= b):
        return Rejected("actuator_value", f"outputs {a0!r}, {a1!r}, {a2!r}, {a3!r}")
    return (a0, a1, a2, a3), m.time_usec * 1e-6


def check_heartbeat(m):
    """HEARTBEAT -> Heartbeat, None for one that is not an autopilot's (a ground station's, another
    companion's), Rejected for a custom_mode that is not PX4's (main << 16 | sub << 24, a sub mode
    only in AUTO) or a system_status beyond MAV_STATE."""
    if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
        return None
    main, sub = (m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF
    if main > PX4_MAIN_MAX or sub > PX4_SUB_MAX or (sub and main != 4):
        return Rejected("heartbeat", f"custom_mode {m.custom_mode} (main {main}, sub {sub})")
    if m.system_status > mavlink.MAV_STATE_FLIGHT_TERMINATION:
        return Rejected("heartbeat", f"system_status {m.system_status}")
    return Heartbeat(bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), main, sub, m.system_status)


def heartbeat_events(old: Heartbeat | None, new: Heartbeat) -> list:
    """[(level, text)] of what changed from `old` (None: the first heartbeat) to `new`."""
    if old is None:
        return [("INFO", f"autopilot heartbeat: mode {mode_name(new.main_mode, new.sub_mode)}, "
                         f"{'armed' if new.armed else 'disarmed'}")]
    out = []
    if (new.main_mode, new.sub_mode) != (old.main_mode, old.sub_mode):
        out.append(("INFO", f"mode {mode_name(old.main_mode, old.sub_mode)} -> "
                            f"{mode_name(new.main_mode, new.sub_mode)}"))
    if new.armed != old.armed:
        out.append(("INFO", "armed" if new.armed else "disarmed"))
    if new.system_status != old.system_status and new.system_status == mavlink.MAV_STATE_CRITICAL:
        out.append(("ERROR", "autopilot system_status CRITICAL (failsafe)"))
    return out


def check_landed_state(m):
    """EXTENDED_SYS_STATE -> its MAV_LANDED_STATE (0..4), else Rejected."""
    ls = m.landed_state
    if not 0 <= ls <= mavlink.MAV_LANDED_STATE_LANDING:
        return Rejected("landed_state", f"landed_state {ls!r}")
    return ls


def check_statustext(m):
    """STATUSTEXT -> (level, "autopilot: text") with at most 50 characters up to the first NUL and
    no control characters (terminal escapes), else Rejected for a severity beyond MAV_SEVERITY."""
    if not 0 <= m.severity <= 7:
        return Rejected("statustext", f"severity {m.severity!r}")
    raw = m.text
    text = raw if isinstance(raw, str) else bytes(raw).decode(errors="replace")     # UTF-8
    text = text.partition("\x00")[0][:STATUSTEXT_MAX_CHARS].translate(_CONTROL_CHARS)
    return STATUSTEXT_LEVELS[m.severity], "autopilot: " + text


def check_command_ack_target(m, system_id: int, component_id: int):
    """COMMAND_ACK -> None when it answers us (system_id, component_id), else Rejected. Its
    target_system / target_component name the sender of the command it answers (common.xml; PX4
    fills them from the command's source: mavlink_main.cpp, Commander's answer_command); 0 is
    "not given" (a MAVLink 1 ACK, or an autopilot that leaves the extension empty) and matches,
    as MAVSDK's MavlinkCommandSender::receive_command_ack does. So a ground station's DENIED ARM
    is never taken for the companion's."""
    ts, tc = m.target_system, m.target_component
    if (ts and ts != system_id) or (tc and tc != component_id):
        return Rejected("ack_not_ours", f"COMMAND_ACK of command {m.command} result {m.result} "
                                        f"for {ts}/{tc}")
    return None


def sample_time_step(t_ms: int, last_ms: int | None, candidate_ms: int | None, max_jump_ms: float) -> str:
    """Is sample time t_ms (ms) the next of a stream whose last accepted time is last_ms?
    -> "next" (0 < step <= max_jump_ms, or the first sample), "moved" (a time base announced
    by the candidate_ms refused just before and confirmed by this one: an autopilot reboot, or a
    genuine gap longer than the bound), "repeat" (the last time again: a lockstep plant repeats
    its first sample until its partner answers; nothing new, so no sample), "refused" (backwards
    or a jump)."""
    if last_ms is None or 0 < t_ms - last_ms <= max_jump_ms:
        return "next"
    if t_ms == last_ms:
        return "repeat"
    if candidate_ms is not None and 0 < t_ms - candidate_ms <= max_jump_ms:
        return "moved"
    return "refused"


def rejected_summary(rejected: Mapping) -> str:
    """'3 attitude value, 1 heartbeat' (kinds with a non-zero count) or 'none'."""
    parts = [f"{n} {k.replace('_', ' ')}" for k, n in rejected.items() if n]
    return ", ".join(parts) if parts else "none"


# --------------------------------------------------------------------------- the state decoder
class StateDecoder:
    """The latest accepted value of each message, closed into a StateSample by the sample
    message (`sample_msg_id`: ATTITUDE, or ATTITUDE_QUATERNION once the autopilot streams it:
    companion/link_commands.request_state_streams). The on_* methods take one message and
    return False when they refused it (a handler's "not accepted"), a StateSample when it
    closed one, else None. `rejected` counts the refusals by kind; the first of each kind is
    also an event in `events` (a deque the link drains; events carry the last sample's time)."""

    def __init__(self, limits: InputLimits):
        self.limits = limits
        self.sample_msg_id = mavlink.MAVLINK_MSG_ID_ATTITUDE
        self.rejected = dict.fromkeys(REJECT_KINDS, 0)
        self.events: deque[LinkEvent] = deque()
        self.seq = 0                   # of the last sample closed
        self.repeats = 0               # sample messages that repeated the last sample's time
        self.t_s = 0.0                 # vehicle time of the last sample closed (s)
        self.pos, self.vel, self.pos_t_s = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -1.0
        self.tick_quat = None          # (t_ms, quaternion) of the last ATTITUDE_QUATERNION when ATTITUDE closes
        self.motors, self.motors_t_s = (0.0, 0.0, 0.0, 0.0), math.nan
        self.heartbeat: Heartbeat | None = None
        self.landed_state = 0
        self.att_t_ms = None           # time of the last accepted sample message (ms)
        self.att_candidate_ms = None   # an out-of-sequence time that the next sample may confirm

    # ----------------------------------------------------------------- counting
    def event(self, level: str, text: str) -> None:
        self.events.append(LinkEvent(self.t_s, level, text))

    def reject(self, r: Rejected) -> bool:
        """Count a refused message; -> False. The first of each kind is an event."""
        n = self.rejected[r.kind] = self.rejected[r.kind] + 1
        if n == 1:     # the counts are reported at the end
            self.event("WARNING", f"link: rejected {r.kind.replace('_', ' ')}: {r.detail} "
                                  f"(further ones counted only)")
        return False

    def handler_error(self, what: str, exc: Exception) -> None:
        """A handler's (or the parser's) exception: counted, the first three and every 1000th said."""
        n = self.rejected["handler_error"] = self.rejected["handler_error"] + 1
        if n <= 3 or n % 1000 == 0:
            self.event("ERROR", f"link: {what} handler failed ({n}): {type(exc).__name__}: {exc}")

    # ----------------------------------------------------------------- sample messages
    def on_attitude(self, m, rx_ns: int):
        got = check_attitude(m, self.limits)
        if type(got) is Rejected:
            return self.reject(got)
        if self.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return None          # validated, but ATTITUDE_QUATERNION closes the samples
        euler, rates = got
        t_ms = m.time_boot_ms
        tq = self.tick_quat
        quat = tq[1] if tq is not None and tq[0] == t_ms else quat_from_euler(*euler)
        return self._close_sample(t_ms, euler, rates, quat, "ATTITUDE", rx_ns)

    def on_attitude_quaternion(self, m, rx_ns: int):
        got = check_quaternion(m)
        if type(got) is Rejected:
            return self.reject(got)
        q, n2 = got
        if self.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self.tick_quat = (m.time_boot_ms, q)      # goes with the ATTITUDE of the same tick
            return None
        rates = check_rates(m.rollspeed, m.pitchspeed, m.yawspeed, self.limits)
        if type(rates) is Rejected:
            return self.reject(rates)
        k = 1.0 / math.sqrt(n2)
        quat = (q[0] * k, q[1] * k, q[2] * k, q[3] * k)
        return self._close_sample(m.time_boot_ms, euler_from_quat(*quat), rates, quat,
                                  "ATTITUDE_QUATERNION", rx_ns)

    def _close_sample(self, t_ms: int, euler, rates, quat, name: str, rx_ns: int):
        """One state sample at vehicle time t_ms (the sample message's own stamp) after the time
        check; the latest position, motors and status go with it."""
        last = self.att_t_ms
        step = sample_time_step(t_ms, last, self.att_candidate_ms, self.limits.max_jump_ms)
        if step == "repeat":
            self.repeats += 1
            return None
        if step == "refused":
            self.att_candidate_ms = t_ms
            return self.reject(Rejected("attitude_time", f"time_boot_ms {t_ms} after {last}"))
        if step == "moved":
            self.event("WARNING", f"link: {name} time base moved from {last} ms to {t_ms} ms")
        self.att_t_ms = t_ms
        self.att_candidate_ms = None
        self.t_s = t_s = t_ms * 1e-3
        hb = self.heartbeat or NO_HEARTBEAT
        self.seq += 1
        return StateSample(
            seq=self.seq, t_ms=t_ms, t_s=t_s, euler=euler, rates_frd=rates, quat_wxyz=quat,
            pos_ned=self.pos, vel_ned=self.vel, pos_t_s=self.pos_t_s, motors=self.motors,
            motors_t_s=self.motors_t_s, armed=hb.armed, main_mode=hb.main_mode,
            sub_mode=hb.sub_mode, system_status=hb.system_status, landed_state=self.landed_state,
            rx_ns=rx_ns)

    # ----------------------------------------------------------------- the other messages
    def on_local_position(self, m):
        got = check_position(m, self.limits, self.pos_t_s)
        if type(got) is Rejected:
            return self.reject(got)
        self.pos, self.vel, self.pos_t_s = got
        return None

    def on_actuator_output(self, m):
        got = check_actuators(m)
        if type(got) is Rejected:
            return self.reject(got)
        self.motors, self.motors_t_s = got
        return None

    def on_heartbeat(self, m):
        """-> True when the autopilot's heartbeat was taken, None for another kind of vehicle's."""
        got = check_heartbeat(m)
        if got is None:
            return None
        if type(got) is Rejected:
            return self.reject(got)
        for level, text in heartbeat_events(self.heartbeat, got):
            self.event(level, text)
        self.heartbeat = got
        return True

    def on_extended_sys_state(self, m):
        got = check_landed_state(m)
        if type(got) is Rejected:
            return self.reject(got)
        self.landed_state = got
        return None

    def on_statustext(self, m):
        got = check_statustext(m)
        if type(got) is Rejected:
            return self.reject(got)
        self.event(*got)
        return None
