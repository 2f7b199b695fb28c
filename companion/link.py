"""The companion's MAVLink 2 link to the autopilot: `CompanionLink`, the facade over three parts
(as MAVSDK splits telemetry / offboard / action):

- companion/link_connection.py: connection strings, the pymavlink connection, the reader thread
  and the loop's own reads (in lockstep with loop.lockstep_spin_s > 0 the loop thread reads and
  dispatches the socket itself, `read_sample()`, and the reader thread parks while it does);
- companion/link_decode.py: every inbound message validated and decoded, purely, into the
  latest-state snapshot (`StateSample`), closed by each sample message (tick contract,
  docs/architecture.md): waiting on `wait_sample()` gives one call per autopilot tick; refusals
  counted by kind; events (mode/arming changes seen in HEARTBEAT, STATUSTEXT) queued for the
  flight log;
- companion/link_commands.py: COMMAND_LONG and its COMMAND_ACK (`send_command()`, and
  `command_long()`, which waits for it), the stream requests, and the companion HEARTBEAT
  (MAV_TYPE_ONBOARD_CONTROLLER) at 1 Hz from a second small thread.
Setpoints are encoded here and sent from the caller's thread (`send_actuator_controls`,
`send_attitude_target`, `send_rates_target`).
"""
from __future__ import annotations

import math
import threading
import time

from mavwire import signing
from mavwire.signing_state import SigningStateError, SigningStateFile, StateSaver
from companion.config import defaults
from companion.control.output import euler_to_quat as quat_from_euler
from companion.link_commands import (MAV_RESULT_NAMES, CommandProtocol, CommandTimeout,  # noqa: F401
                                     HeartbeatSender, PendingCommand, command_timeout_text,
                                     request_state_streams, state_streams)
from companion.link_connection import (READ_LEASE_NS, READ_LEASE_S, SERIAL_BAUD_RATES,  # noqa: F401
                                       SERIAL_DEFAULT_BAUD, SETPOINT_IDS, STREAM_IDS, Connection,
                                       ConnectionSpec, LinkError, open_connection, parse_connection)
from companion.link_decode import (REJECT_KINDS, STATUSTEXT_LEVELS, InputLimits,  # noqa: F401
                                   LinkEvent, StateDecoder, check_command_ack_target, rejected_summary)
from companion.mav import mavlink
from companion.vehicle_state import StateSample

# SET_ATTITUDE_TARGET type_mask: ignore the three body rates, use attitude + thrust.
ATTITUDE_TARGET_IGNORE_RATES = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)

# SET_ATTITUDE_TARGET type_mask of rates mode: attitude ignored, body rates + thrust used (PX4
# mavlink_receiver: attitude ignored and roll and pitch rates given -> vehicle_rates_setpoint).
ATTITUDE_TARGET_RATES_ONLY = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE

__all__ = ["CompanionLink", "ConnectionSpec", "LinkError", "CommandTimeout", "LinkEvent",
           "PendingCommand", "parse_connection", "open_connection", "state_streams",
           "request_state_streams", "quat_from_euler"]


class CompanionLink:
    """MAVLink 2 link to one autopilot. `start()` the threads, `close()` when done.

    input_limits: the `link.input_limits` config section, as a mapping or an InputLimits (None:
    the shipped defaults); every inbound field is checked against it before use
    (docs/companion.md "Inbound validation").
    signing_state: with a signing key, the file the signing timestamps (ours, the autopilot's)
    are restored from and saved to every second and at close() (mavwire/signing_state.py), so
    a packet captured before a restart is refused after it; None: not kept.
    """

    def __init__(self, connection: str | ConnectionSpec, system_id: int = 1, component_id: int = 191,
                 target_system: int = 1, target_component: int = 1, heartbeat_hz: float = 1.0,
                 signing_key: bytes | None = None, input_limits=None, signing_state=None):
        self.spec = connection if isinstance(connection, ConnectionSpec) else parse_connection(connection)
        self.system_id = system_id
        self.component_id = component_id
        self.target_system = target_system
        self.target_component = target_component
        self.counters = {"rx": 0, "bad_data": 0, "samples": 0, "tx_setpoints": 0, "tx_commands": 0,
                         "ignored_source": 0}
        self._decoder = StateDecoder(self._limits(input_limits))
        # inbound values refused before use, by kind (REJECT_KINDS); the first of each kind is
        # also an event. A handler exception counts as "handler_error".
        self.rejected = self._decoder.rejected
        self._dispatch = {}
        self._connection = c = Connection(self.spec, system_id, component_id, signing_key,
                                          (target_system, target_component), self._dispatch,
                                          self.counters, self._decoder.handler_error)
        self.conn = c.conn
        self._commands = CommandProtocol(c.send, c.conn.mav, (target_system, target_component),
                                         self.counters, c.stop)
        self._heartbeat = HeartbeatSender(c.send, c.conn.mav, heartbeat_hz, c.stop)
        self._cond = threading.Condition()
        self._threads: list[threading.Thread] = []
        self._latest: StateSample | None = None
        self._last_heartbeat_ns = None
        self._heartbeat_seen = threading.Event()
        self._dispatch.update(self._handlers())
        # MAVLink 2 signing: rejections counted by kind as counters["signing_rejected_<kind>"]
        self.signing = self.conn.signing_guard
        self.signing_saver = None          # StateSaver of the signing state file, if any
        if self.signing is not None:
            self.signing.bind(self.counters, self._on_signing_reject)
            if signing_state is not None:
                self.signing_saver = self._restore_signing(signing_state)

    def _restore_signing(self, path) -> StateSaver:
        """The signing timestamps from the state file (before the first packet), and the saver
        that keeps it current; LinkError (one line) for a file that cannot be used."""
        state = SigningStateFile(path)
        try:
            saved = state.load(self.signing.fingerprint)
        except SigningStateError as exc:
            self._connection.close_socket()
            raise LinkError(str(exc)) from None
        self.signing.restore(saved)
        return StateSaver(self.signing, state,
                          on_error=lambda text: self._decoder.event("WARNING", text))

    def _handlers(self) -> dict:
        d = self._decoder
        return {
            mavlink.MAVLINK_MSG_ID_ATTITUDE: lambda m: self._publish(d.on_attitude(m, time.monotonic_ns())),
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                lambda m: self._publish(d.on_attitude_quaternion(m, time.monotonic_ns())),
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: d.on_local_position,
            mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: d.on_actuator_output,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: d.on_extended_sys_state,
            mavlink.MAVLINK_MSG_ID_STATUSTEXT: d.on_statustext,
            mavlink.MAVLINK_MSG_ID_COMMAND_ACK: self._on_command_ack,
        }

    @staticmethod
    def _limits(limits) -> InputLimits:
        if isinstance(limits, InputLimits):
            return limits
        return InputLimits.from_mapping(defaults()["link"]["input_limits"] if limits is None else limits)

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> "CompanionLink":
        for name, target in (("mav-reader", self._connection.reader_loop),
                             ("mav-heartbeat", self._heartbeat.run)):
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        if self.signing_saver is not None:
            self.signing_saver.start()
        return self

    def close(self) -> None:
        self._connection.stop_reads()
        for th in self._threads:
            th.join(timeout=1.0)
        self._threads.clear()
        if self.signing_saver is not None:
            self.signing_saver.stop()     # the last timestamps, marked clean
        self._connection.close_socket()
        with self._cond:
            self._cond.notify_all()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # ----------------------------------------------------------------- configuration
    @property
    def sample_msg_id(self) -> int:
        """The message that closes a state sample (one per autopilot tick): ATTITUDE, or
        ATTITUDE_QUATERNION (request_state_streams: one state message per tick carrying the
        quaternion and the rates; ATTITUDE switched off)."""
        return self._decoder.sample_msg_id

    @sample_msg_id.setter
    def sample_msg_id(self, msg_id: int) -> None:
        self._decoder.sample_msg_id = msg_id

    def set_input_limits(self, limits) -> None:
        """The sanity bounds of inbound fields (config `link.input_limits`; None: shipped defaults)."""
        self._decoder.limits = self._limits(limits)

    @property
    def input_limits(self) -> InputLimits:
        return self._decoder.limits

    @property
    def max_jump_ms(self) -> float:
        return self._decoder.limits.max_jump_ms

    @property
    def system_status(self) -> int:
        """MAV_STATE of our HEARTBEAT (BOOT until companion/health.py sets it)."""
        return self._heartbeat.system_status

    @system_status.setter
    def system_status(self, status: int) -> None:
        """A change is announced at once with an extra HEARTBEAT (when heartbeats are on), so a
        listener sees every state, however short, and not up to a period later."""
        changed = status != self._heartbeat.system_status
        self._heartbeat.system_status = status
        if changed and self._heartbeat.period_s > 0 and self._threads:   # started, not closed
            self._heartbeat.send()

    @property
    def heartbeat_period_s(self) -> float:
        return self._heartbeat.period_s

    # ----------------------------------------------------------------- inbound (reader thread)
    def _publish(self, sample):
        """A handler's result: a new StateSample becomes the latest (waiters woken)."""
        if type(sample) is StateSample:
            with self._cond:
                self._latest = sample
                self.counters["samples"] += 1
                self._cond.notify_all()
            return None
        return sample

    def _on_heartbeat(self, m):
        taken = self._decoder.on_heartbeat(m)
        if taken:
            self._last_heartbeat_ns = time.monotonic_ns()
            self._heartbeat_seen.set()
        return taken

    def _on_command_ack(self, m):
        """An ACK for another system or component (a ground station's) is counted, never ours."""
        not_ours = check_command_ack_target(m, self.system_id, self.component_id)
        if not_ours is not None:
            return self._decoder.reject(not_ours)
        return self._commands.on_command_ack(m)

    def _on_signing_reject(self, kind: str, msg_id: int) -> None:
        """Reader thread: the first rejection of each kind becomes a flight-log event (the
        counters hold the totals)."""
        if self.counters[signing.COUNTER_PREFIX + kind] == 1:
            self._decoder.event("WARNING", f"signing: rejected a {signing.KIND_TEXT[kind]} "
                                           f"{signing.message_name(mavlink, msg_id)} (counted from now on)")

    def rejected_summary(self) -> str:
        """'3 attitude value, 1 heartbeat' (kinds with a non-zero count) or 'none'."""
        return rejected_summary(self.rejected)

    # ----------------------------------------------------------------- snapshot API
    def latest(self) -> StateSample | None:
        """The most recent state sample (or None before the first ATTITUDE)."""
        return self._latest

    def _newer(self, after_seq: int) -> StateSample | None:
        latest = self._latest
        return latest if latest is not None and latest.seq > after_seq else None

    def wait_sample(self, after_seq: int, timeout_s: float) -> StateSample | None:
        """Block until a sample newer than `after_seq` exists; None on timeout or close."""
        with self._cond:
            latest = self._newer(after_seq)
            if latest is not None:
                return latest
            stop = self._connection.stop
            self._cond.wait_for(lambda: stop.is_set() or self._newer(after_seq) is not None, timeout_s)
            return self._newer(after_seq)

    def read_sample(self, after_seq: int, timeout_s: float, spin=None) -> StateSample | None:
        """wait_sample() for lockstep, in the caller's thread: it reads and dispatches the socket
        itself (no reader-thread hand-over: one wake-up per tick instead of two), busy-polling the
        non-blocking socket for `spin.begin()` s (mavwire.spin_wait.SpinBudget; None: never),
        then blocking in select(). Every message goes through the same drain() and handlers as
        in the reader thread. The reader thread reads whenever the loop does not: before the
        first call, READ_LEASE_S after the last one (or at once after release_reads()), and on
        links without a datagram socket (serial, TCP), where this is wait_sample()."""
        if not self._connection.own_reads:
            return self.wait_sample(after_seq, timeout_s)
        return self._connection.read_until(lambda: self._newer(after_seq), timeout_s, spin)

    def release_reads(self) -> None:
        """The loop stopped calling read_sample(): the reader thread takes the socket back now."""
        self._connection.release_reads()

    def wait_heartbeat(self, timeout_s: float) -> bool:
        """Wait for the autopilot's first HEARTBEAT; True if one arrived."""
        return self._heartbeat_seen.wait(timeout_s)

    def heartbeat_age_s(self) -> float:
        """Wall seconds since the last autopilot HEARTBEAT (inf if none yet)."""
        last = self._last_heartbeat_ns
        return math.inf if last is None else (time.monotonic_ns() - last) * 1e-9

    def rx_age_s(self) -> float:
        """Wall seconds since the last handled message from the autopilot (inf if none yet)."""
        last = self._connection.last_rx_ns
        return math.inf if last is None else (time.monotonic_ns() - last) * 1e-9

    def drain_events(self) -> list[LinkEvent]:
        events = self._decoder.events
        out = []
        while events:
            out.append(events.popleft())
        return out

    # ----------------------------------------------------------------- setpoints
    def send_statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT (MAV_SEVERITY, at most 50 characters: longer text is cut)."""
        self._connection.send(self.conn.mav.statustext_encode(severity, text.encode("utf-8", "replace")[:50]))

    def send_actuator_controls(self, t_usec: int, roll: float, pitch: float, yaw: float,
                               thrust: float) -> None:
        """SET_ACTUATOR_CONTROL_TARGET group 0: normalised roll, pitch, yaw [-1,1], thrust [0,1];
        time_usec = the state sample's time (lockstep contract)."""
        c = self._connection
        with c.send_lock:
            c.encode(mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET, t_usec, 0,
                     self.target_system, self.target_component,
                     (roll, pitch, yaw, thrust, 0.0, 0.0, 0.0, 0.0))
        self.counters["tx_setpoints"] += 1

    def send_attitude_target(self, t_ms: int, quat_wxyz, thrust: float) -> None:
        """SET_ATTITUDE_TARGET: attitude quaternion [w,x,y,z] + thrust [0,1], body rates ignored;
        time_boot_ms = the state sample's time."""
        c = self._connection
        with c.send_lock:
            c.encode(mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, t_ms, self.target_system,
                     self.target_component, ATTITUDE_TARGET_IGNORE_RATES, tuple(quat_wxyz),
                     0.0, 0.0, 0.0, thrust)
        self.counters["tx_setpoints"] += 1

    def send_rates_target(self, t_ms: int, rates_frd, thrust: float) -> None:
        """SET_ATTITUDE_TARGET, rates mode: body rates (p, q, r) rad/s + thrust [0,1], attitude
        ignored; time_boot_ms = the state sample's time."""
        self._connection.send(self.conn.mav.set_attitude_target_encode(
            t_ms, self.target_system, self.target_component, ATTITUDE_TARGET_RATES_ONLY,
            (1.0, 0.0, 0.0, 0.0), rates_frd[0], rates_frd[1], rates_frd[2], thrust))
        self.counters["tx_setpoints"] += 1

    def send_setpoint(self, sp) -> None:
        """One tick's companion/setpoint.py Setpoint, encoded as its mode's message."""
        if sp.mode == "torque":
            self.send_actuator_controls(sp.t_ms * 1000, sp.value[0], sp.value[1], sp.value[2], sp.thrust)
        elif sp.mode == "rates":
            self.send_rates_target(sp.t_ms, sp.value, sp.thrust)
        else:
            self.send_attitude_target(sp.t_ms, sp.value, sp.thrust)

    # ----------------------------------------------------------------- commands and heartbeat
    def send_heartbeat(self) -> None:
        self._heartbeat.send()

    def send_command(self, command: int, params=(), confirmation: int = 0) -> PendingCommand:
        """CommandProtocol.send_command: one COMMAND_LONG, its result on the PendingCommand."""
        return self._commands.send_command(command, params, confirmation)

    def forget(self, pending: PendingCommand) -> None:
        """Stop routing ACKs to `pending` (its wait is over); a later ACK goes to a newer one."""
        self._commands.forget(pending)

    def command_long(self, command: int, params=(), timeout_s: float = 0.5, retries: int = 3) -> int:
        """CommandProtocol.command_long: send and wait for the ACK -> MAV_RESULT (CommandTimeout)."""
        return self._commands.command_long(command, params, timeout_s, retries)

    def set_message_interval(self, msg_id: int, rate_hz: float, timeout_s: float = 0.5,
                             retries: int = 3) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): stream msg_id at rate_hz (0 → autopilot default,
        < 0 → off)."""
        return self._commands.set_message_interval(msg_id, rate_hz, timeout_s, retries)

    def set_mode_offboard(self, timeout_s: float = 0.5, retries: int = 3) -> int:
        """DO_SET_MODE (176) to PX4 OFFBOARD: base mode CUSTOM, main mode 6."""
        return self._commands.set_mode_offboard(timeout_s, retries)

    def arm(self, armed: bool = True, force: bool = False, timeout_s: float = 0.5,
            retries: int = 3) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM (400); force sends param2 = 21196 (PX4's magic)."""
        return self._commands.arm(armed, force, timeout_s, retries)
