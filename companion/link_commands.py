"""The link's command protocol and heartbeat (thin shell over a send function).

`CommandProtocol`: COMMAND_LONG out, its COMMAND_ACK routed back to the `PendingCommand` of the
command it answers (`send_command()` returns at once; `command_long()` waits on the wall clock and
resends with confirmation + 1), and the commands the companion sends (message intervals, OFFBOARD,
arm/disarm). `HeartbeatSender`: the companion's HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) at
heartbeat_hz from its own thread. `request_state_streams()`: the per-tick state streams asked of
the autopilot (MAV_CMD_SET_MESSAGE_INTERVAL, common.xml).
"""
from __future__ import annotations

import threading
import time

from companion.link_connection import LinkError
from companion.mav import mavlink
from companion.vehicle_state import PX4_MAIN_OFFBOARD

MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
PX4_FORCE_ARM_MAGIC = 21196.0     # MAV_CMD_COMPONENT_ARM_DISARM param2: force (PX4 Commander.cpp)


class CommandTimeout(LinkError):
    """No COMMAND_ACK after all retries."""


def command_timeout_text(command: int, retries: int, timeout_s: float) -> str:
    return f"no COMMAND_ACK for command {command} after {retries + 1} tries ({timeout_s} s each)"


class PendingCommand:
    """One COMMAND_LONG sent by `CommandProtocol.send_command()`: `result` is its MAV_RESULT once
    the reader thread has routed its COMMAND_ACK here (None until then; IN_PROGRESS is not a
    result)."""
    __slots__ = ("command", "event", "result")

    def __init__(self, command: int):
        self.command = command
        self.event = threading.Event()
        self.result = None

    @property
    def answered(self) -> bool:
        return self.event.is_set()


class CommandProtocol:
    """COMMAND_LONG to (target_system, target_component) through `send(msg)`, encoded by `mav`;
    `on_command_ack` is the COMMAND_ACK handler (the reader thread). `stop`: the link's close
    event (a command_long() in progress gives up after the try under way)."""

    def __init__(self, send, mav, target: tuple, counters: dict, stop: threading.Event):
        self._send = send
        self._mav = mav
        self.target_system, self.target_component = target
        self.counters = counters
        self._stop = stop
        self._lock = threading.Lock()
        self._acks: dict[int, list[PendingCommand]] = {}

    def on_command_ack(self, m) -> None:
        with self._lock:
            waiters = self._acks.get(m.command)
            if not waiters:
                return
            if m.result == mavlink.MAV_RESULT_IN_PROGRESS:
                return
            for w in waiters:
                w.result = m.result
                w.event.set()
            del self._acks[m.command]

    def send_command(self, command: int, params=(), confirmation: int = 0) -> PendingCommand:
        """Send one COMMAND_LONG without waiting; the returned PendingCommand gets the result of
        the next COMMAND_ACK for `command` (the reader thread sets it). `forget()` it when giving
        up. The caller decides how long to wait, and on which clock (companion/offboard_sequence.py
        counts vehicle time in lockstep)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError("COMMAND_LONG takes at most 7 params")
        pending = PendingCommand(command)
        with self._lock:
            self._acks.setdefault(command, []).append(pending)
        self._send(self._mav.command_long_encode(
            self.target_system, self.target_component, command, int(confirmation), *p))
        self.counters["tx_commands"] += 1
        return pending

    def forget(self, pending: PendingCommand) -> None:
        """Stop routing ACKs to `pending` (its wait is over); a later ACK goes to a newer one."""
        with self._lock:
            lst = self._acks.get(pending.command)
            if lst and pending in lst:
                lst.remove(pending)
                if not lst:
                    del self._acks[pending.command]

    def command_long(self, command: int, params=(), timeout_s: float = 0.5, retries: int = 3) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; resend (confirmation + 1) on timeout.

        Returns the MAV_RESULT. Raises CommandTimeout after `retries` resends without an ACK.
        Blocks on the wall clock: the flight's own sequence uses send_command() instead (which
        refuses more than 7 params before anything is sent).
        """
        for attempt in range(retries + 1):
            pending = self.send_command(command, params, attempt)
            if pending.event.wait(timeout_s):
                return pending.result
            self.forget(pending)
            if self._stop.is_set():
                break
        raise CommandTimeout(command_timeout_text(command, retries, timeout_s))

    def set_message_interval(self, msg_id: int, rate_hz: float, timeout_s: float = 0.5,
                             retries: int = 3) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): stream msg_id at rate_hz (0 → autopilot default,
        < 0 → off)."""
        interval_us = 0.0 if rate_hz == 0 else -1.0 if rate_hz < 0 else 1e6 / rate_hz
        return self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us),
                                 timeout_s, retries)

    def set_mode_offboard(self, timeout_s: float = 0.5, retries: int = 3) -> int:
        """DO_SET_MODE (176) to PX4 OFFBOARD: base mode CUSTOM, main mode 6."""
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                 (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0),
                                 timeout_s, retries)

    def arm(self, armed: bool = True, force: bool = False, timeout_s: float = 0.5,
            retries: int = 3) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM (400); force sends param2 = 21196 (PX4's magic)."""
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                 (1.0 if armed else 0.0, PX4_FORCE_ARM_MAGIC if force else 0.0),
                                 timeout_s, retries)


class HeartbeatSender:
    """The companion's HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, no autopilot, `system_status`
    (MAV_STATE; BOOT until companion/health.py sets it), every 1/heartbeat_hz s from `run()`
    (the heartbeat thread) until `stop` is set; heartbeat_hz <= 0: none sent by the thread."""

    def __init__(self, send, mav, heartbeat_hz: float, stop: threading.Event):
        self._send = send
        self._mav = mav
        self._stop = stop
        self.period_s = 1.0 / heartbeat_hz if heartbeat_hz > 0 else 0.0
        self.system_status = mavlink.MAV_STATE_BOOT

    def send(self) -> None:
        self._send(self._mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            self.system_status))

    def run(self) -> None:
        if self.period_s <= 0:
            return
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.send()
            next_t += self.period_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))


# --------------------------------------------------------------------------- streams
def state_streams(rate_hz: float) -> tuple:
    """(message id, rate Hz) the companion asks the autopilot for, in this order (0 = the
    autopilot's default, -1 = off). One state message per tick, ATTITUDE_QUATERNION (attitude and
    body rates; it closes a sample), with position/velocity and the motor outputs at the same
    rate; ATTITUDE and the streams the companion does not read switched off on this link."""
    return ((mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate_hz),
            (mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, rate_hz),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, -1),
            (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, -1),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, -1))


def request_state_streams(link, rate_hz: float, timeout_s: float = 0.5, retries: int = 3) -> list:
    """Ask for state_streams(rate_hz) (SET_MESSAGE_INTERVAL each); samples are closed by
    ATTITUDE_QUATERNION once the autopilot accepted it at rate_hz, else (an autopilot without the
    stream) by ATTITUDE. -> [(message id, MAV_RESULT)] of the requests that were not accepted."""
    refused = []
    for mid, hz in state_streams(rate_hz):
        r = link.set_message_interval(mid, hz, timeout_s, retries)
        if r != mavlink.MAV_RESULT_ACCEPTED:
            refused.append((mid, r))
        elif mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            link.sample_msg_id = mid
    if link.sample_msg_id != mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, rate_hz, timeout_s, retries)
    return refused
