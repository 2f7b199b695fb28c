"""The plant's MAVLink endpoint (thin shell): HEARTBEAT and streams on a simulated-time scheduler,
command handling (each COMMAND_LONG answered by COMMAND_ACK), offboard setpoints, params,
TIMESYNC, and counters of bad input. No clock of its own: the sim loop passes simulated time t.

Tick contract (docs/architecture.md): every message due at t carries time_boot_ms = round(t*1000)
(time_usec = round(t*1e6)); ATTITUDE is sent LAST in a tick and so closes a state sample (with
ATTITUDE switched off, ATTITUDE_QUATERNION, sent last of the rest, closes it). A tick's messages
leave in one datagram.
"""
from __future__ import annotations

import math

from mavwire import signing
from mavwire.datagram import DatagramParser, PacketEncoder

from . import modes
from .flight_controller import SEV_CRITICAL, SEV_INFO, SEV_WARNING, FlightController
from .esc_wire import ESC_CONNECTION_TYPE_DSHOT, ESC_INFO, ESC_STATUS, esc_info, esc_status
from .mav import PLANT_COMPONENT_ID, PLANT_SYSTEM_ID, mavlink, mavutil
from .setpoints import validate_actuator_controls, validate_attitude_target

# message ids
HEARTBEAT, SYS_STATUS, ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED = 0, 1, 30, 31, 32
ATTITUDE_TARGET, HIGHRES_IMU, AUTOPILOT_VERSION, HOME_POSITION = 83, 105, 148, 242
EXTENDED_SYS_STATE, ACTUATOR_OUTPUT_STATUS = 245, 375

# default stream intervals, s (docs/architecture.md); order = send order: ATTITUDE_QUATERNION,
# then ATTITUDE last (the sample-closing messages). ESC_INFO / ESC_STATUS at 10 Hz as PX4's
# MAVLINK_MODE_ONBOARD streams them (mavlink_main.cpp configure_streams_to_default); they start
# off unless the endpoint is made with esc_streams=True (ESC_STREAMS_NOTE), and a client turns
# them on with MAV_CMD_SET_MESSAGE_INTERVAL (interval 0: these 10 Hz)
DEFAULT_INTERVALS_S = {
    HEARTBEAT: 1.0, SYS_STATUS: 1.0, EXTENDED_SYS_STATE: 1.0, HOME_POSITION: 2.0,
    HIGHRES_IMU: 0.02, LOCAL_POSITION_NED: 1.0 / 30.0, ACTUATOR_OUTPUT_STATUS: 0.1,
    ESC_INFO: 0.1, ESC_STATUS: 0.1,
    ATTITUDE_TARGET: 0.1, ATTITUDE_QUATERNION: 0.02, ATTITUDE: 0.02,
}
REQUESTABLE = set(DEFAULT_INTERVALS_S) | {AUTOPILOT_VERSION}
ESC_IDS = (ESC_INFO, ESC_STATUS)
# why ESC streams start off: the companion (companion/link.py) counts a message of an id its
# pymavlink lacks (MAVLink_unknown, msgid -2) as bad data, and with signing companion/signing.py
# verifies such messages after the rest of their datagram, so their timestamps read as replays
TICK_IDS = (ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ACTUATOR_OUTPUT_STATUS)  # PacketEncoder
SETPOINT_IDS = (mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET, mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)

FORCE_MAGIC = 21196                       # MAV_CMD_COMPONENT_ARM_DISARM param2: force
BAD_INPUT_TEXT_PERIOD_S = 1.0             # STATUSTEXT about bad input at most this often (sim s)
# MAV_CMD_INJECT_FAILURE (FAILURE_UNIT_SYSTEM_MOTOR) -> Vehicle fault (kind, magnitude); see docs/mavlink.md
FAILURE_TYPE_TO_FAULT = {0: ("clear", None), 1: ("off", None), 2: ("stuck", None),
                         4: ("bias", 0.10), 5: ("gain", 0.8)}
HOME_LAT_E7, HOME_LON_E7, HOME_ALT_MM = 473977420, 85455940, 488000   # PX4 SITL default home
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
# one tick's messages leave in one write (one UDP datagram, as PX4 fills its UDP buffer); a
# write is flushed early before it would grow past this (below a 1500-byte Ethernet MTU)
MAX_DATAGRAM_BYTES = 1400
COUNTER_NAMES = ("bad_data", "wrong_target", "setpoints_rejected", "setpoints_clamped", "setpoints_received",
                 "commands_received", "commands_unsupported", "link_errors", "lockstep_timeouts")


class PacketBatch:
    """pymavlink's MAVLink.file for the endpoint: packets are collected (already signed, each
    whole) and handed to the link in one write by flush(), one UDP datagram instead of one per
    message (each sendto wakes the receiver: the costliest part of a tick, docs/mavlink.md)."""

    def __init__(self, conn, max_bytes: int = MAX_DATAGRAM_BYTES):
        self.conn = conn
        self.max_bytes = int(max_bytes)
        self._parts: list = []
        self._len = 0

    def write(self, buf) -> None:
        if self._len and self._len + len(buf) > self.max_bytes:
            self.flush()
        self._parts.append(buf)
        self._len += len(buf)

    def flush(self) -> None:
        if not self._parts:
            return
        data = self._parts[0] if len(self._parts) == 1 else b"".join(self._parts)
        self._parts.clear()
        self._len = 0
        self.conn.write(data)


class MavlinkEndpoint:
    def __init__(self, conn, fc: FlightController, inject_fault=None, tick_s: float = 0.001,
                 home_ned=(0.0, 0.0, 0.0), esc=None, esc_streams: bool = False):
        self.conn = conn
        self.mav = conn.mav
        # everything sent goes through one batch, flushed at the end of each emit() and poll()
        self.batch = PacketBatch(conn)
        self.mav.file = self.batch
        # the setpoint of every tick decoded by DatagramParser, the rest by mav.parse_buffer
        self._parse = DatagramParser(self.mav, SETPOINT_IDS).parse
        self._encode = PacketEncoder(self.mav, TICK_IDS).send
        self.fc = fc
        self.inject_fault = inject_fault          # callable(motor 1..4, kind, magnitude) or None
        self.esc = esc                            # callable() -> esc.EscSample, or None (no ESC streams)
        self._esc_sample = (None, None)           # (t, sample): ESC_INFO and ESC_STATUS share one
        self._esc_counter = 0
        self._esc_errors = [0, 0, 0, 0]
        self.tick_s = float(tick_s)
        self.home_ned = tuple(home_ned)
        self.counters = {k: 0 for k in COUNTER_NAMES}
        self.intervals = dict(DEFAULT_INTERVALS_S)   # msg id -> interval s, or None = off
        if esc is None or not esc_streams:
            for i in ESC_IDS:
                self.intervals[i] = None
        self.next_due = {k: 0.0 for k in self.intervals}
        self.latest_setpoint_ms = -1              # newest stamp of a valid setpoint (lockstep)
        self._last_tick_ids = []                  # what the last emit() sent (repeat_tick)
        self.t = 0.0
        self.landed = True
        self.meas = None
        self._last_bad_text_t = -math.inf
        # UDP carries whole packets per datagram: a truncated frame at a datagram's end is dropped
        # (counted as bad data) instead of swallowing the start of the next datagram.
        self._datagram_link = isinstance(conn, (mavutil.mavudp, mavutil.mavmcast))
        # MAVLink 2 signing (mav.open_link with a key): what it rejects never reaches handle();
        # counted as signing_rejected_<kind>, and said in a rate-limited STATUSTEXT
        self.signing = getattr(conn, "signing_guard", None)
        self._last_signing_text_t = -math.inf
        if self.signing is not None:
            self.signing.bind(self.counters, self._on_signing_reject)

    # ------------------------------------------------------------------ receive
    def poll(self, t: float) -> int:
        """Read everything waiting on the link (non-blocking) and handle it. -> messages handled."""
        self.t = t
        n = 0
        conn = self.conn
        while True:
            try:
                data = conn.recv()
            except OSError:
                self.counters["link_errors"] += 1
                break
            if not data:
                break
            try:
                msgs = self._parse(data)
            except Exception:                 # pymavlink raising on hostile bytes: count, never crash
                msgs = None
                self._bad_input("bad_data", "link: unparsable bytes dropped")
                self._reset_parser()
            for m in msgs or ():
                self.handle(m)
                n += 1
            if self._datagram_link and self.mav.buf_len() > 0:
                self._bad_input("bad_data", "link: truncated packet dropped")
                self._reset_parser()
        self.batch.flush()     # answers (COMMAND_ACK, PARAM_VALUE, ...) leave now
        return n

    def flush(self) -> None:
        """Send whatever is queued (statustexts sent between ticks, before closing the link)."""
        self.batch.flush()

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def handle(self, m) -> None:
        mtype = m.get_type()
        try:
            if mtype == "BAD_DATA":
                self._bad_input("bad_data", "link: garbage bytes / bad CRC dropped")
            elif mtype == "SET_ACTUATOR_CONTROL_TARGET":
                self._on_actuator_target(m)
            elif mtype == "SET_ATTITUDE_TARGET":
                self._on_attitude_target(m)
            elif mtype == "COMMAND_LONG":
                self._on_command_long(m)
            elif mtype == "TIMESYNC":
                if m.tc1 == 0:
                    self.mav.timesync_send(int(round(self.t * 1e9)), m.ts1)
            elif mtype == "PARAM_REQUEST_LIST":
                if self._for_me(m):
                    for i in range(len(self.fc.params.param_table())):
                        self._send_param(i)
            elif mtype == "PARAM_REQUEST_READ":
                if self._for_me(m):
                    self._send_param(self._param_index(m.param_id, m.param_index))
            elif mtype == "PARAM_SET":
                if self._for_me(m):   # parameters are read-only here: answer with the current value
                    self._send_param(self._param_index(m.param_id, -1))
        except Exception as e:  # a handler bug must never take the plant down
            self.counters["link_errors"] += 1
            self.statustext(SEV_WARNING, f"link: error handling {mtype}: {type(e).__name__}")

    def _for_me(self, m) -> bool:
        ok = (m.target_system in (0, PLANT_SYSTEM_ID)
              and getattr(m, "target_component", 0) in (0, PLANT_COMPONENT_ID))
        if not ok:
            self.counters["wrong_target"] += 1
        return ok

    def _bad_input(self, counter: str, text: str) -> None:
        """Count; say `text (count)` at most once per BAD_INPUT_TEXT_PERIOD_S (sim s). STATUSTEXT
        holds 50 characters: every text here is at most 40, so the count is never cut off."""
        self.counters[counter] += 1
        if self.t - self._last_bad_text_t >= BAD_INPUT_TEXT_PERIOD_S:
            self._last_bad_text_t = self.t
            self.statustext(SEV_WARNING, f"{text} ({self.counters[counter]})")

    def _on_signing_reject(self, kind: str, msg_id: int) -> None:
        """A message the signing check refused (unsigned, badly signed or replayed): commands,
        mode changes and setpoints from such a sender are never acted on. Says why at most once
        per BAD_INPUT_TEXT_PERIOD_S (sim s)."""
        if self.t - self._last_signing_text_t < BAD_INPUT_TEXT_PERIOD_S:
            return
        self._last_signing_text_t = self.t
        n = self.counters[signing.COUNTER_PREFIX + kind]
        name = signing.message_name(mavlink, msg_id)
        text = f"signing: {signing.KIND_TEXT[kind]} {name} refused ({n})"
        if len(text) > 50:
            text = f"signing: {signing.KIND_TEXT[kind]} msg {msg_id} refused ({n})"
        self.statustext(SEV_WARNING, text)

    def _accept_stamp(self, stamp_ms: int) -> None:
        self.counters["setpoints_received"] += 1
        if stamp_ms > self.latest_setpoint_ms:
            self.latest_setpoint_ms = stamp_ms

    def _on_actuator_target(self, m) -> None:
        if not self._for_me(m):
            return
        if m.group_mlx != 0:
            self._bad_input("setpoints_rejected", "offboard: actuator group != 0 ignored")
            return
        stamp_ms = int(m.time_usec // 1000)
        sp, clamped = validate_actuator_controls(m.controls, stamp_ms)
        if sp is None:
            self._bad_input("setpoints_rejected", "offboard: NaN/inf actuator sp rejected")
            return
        if clamped:
            self._bad_input("setpoints_clamped", "offboard: actuator sp clamped to range")
        self.fc.on_actuator_setpoint(self.t, sp)
        self._accept_stamp(stamp_ms)

    def _on_attitude_target(self, m) -> None:
        if not self._for_me(m):
            return
        sp, clamped = validate_attitude_target(
            m.type_mask, m.q, (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate), m.thrust,
            m.time_boot_ms, self.fc.params.gains.rate_max)
        if sp is None:
            self._bad_input("setpoints_rejected", "offboard: NaN/inf attitude sp rejected")
            return
        if clamped:
            self._bad_input("setpoints_clamped", "offboard: attitude sp clamped to range")
        self.fc.on_attitude_setpoint(self.t, sp)
        self._accept_stamp(int(m.time_boot_ms))

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, m) -> None:
        if not self._for_me(m):
            return
        self.counters["commands_received"] += 1
        cmd = m.command
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        text = ""
        send_after = None
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                result = modes.RESULT_DENIED
            else:
                # landed as the autopilot last stepped on it, not as last emitted: the same
                # answer whether the command was read before or after this tick's emit
                landed = self.landed if self.fc.step_landed is None else self.fc.step_landed
                result, text = self.fc.request_arm(p[0] == 1.0, p[1] == FORCE_MAGIC, landed)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode = modes.mode_from_set_mode(p[0], p[1], p[2])
            if mode is None:
                result, text = modes.RESULT_DENIED, "Unknown mode"
            else:
                result, text = self.fc.request_mode(mode)
        elif cmd == mavlink.MAV_CMD_NAV_LAND:   # MAVSDK action.land(); PX4 commander: NAV_LAND -> AUTO.LAND
            result, text = self.fc.request_mode(modes.AUTO_LAND)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(p[0], p[1])
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(p[0]) if math.isfinite(p[0]) else -1
            if msg_id in REQUESTABLE and not (msg_id in ESC_IDS and self.esc is None):
                result, send_after = modes.RESULT_ACCEPTED, msg_id
            else:
                result = modes.RESULT_UNSUPPORTED
        elif cmd == mavlink.MAV_CMD_INJECT_FAILURE:
            result, text = self._inject(p[0], p[1], p[2])
        else:
            result = modes.RESULT_UNSUPPORTED
        if result == modes.RESULT_UNSUPPORTED:
            self.counters["commands_unsupported"] += 1
        self.mav.command_ack_send(cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        if text:
            sev = SEV_INFO if result == modes.RESULT_ACCEPTED else SEV_CRITICAL
            self.statustext(sev, text)
        if send_after is not None:
            self._send(send_after, self.t)

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id_f) and math.isfinite(interval_us)):
            return modes.RESULT_DENIED
        msg_id = int(msg_id_f)
        if msg_id not in DEFAULT_INTERVALS_S or (msg_id in ESC_IDS and self.esc is None):
            return modes.RESULT_UNSUPPORTED
        if interval_us == -1:
            self.intervals[msg_id] = None
        elif interval_us == 0:
            self.intervals[msg_id] = DEFAULT_INTERVALS_S[msg_id]
        elif interval_us > 0:
            self.intervals[msg_id] = interval_us * 1e-6
        else:
            return modes.RESULT_DENIED
        self.next_due[msg_id] = self.t
        return modes.RESULT_ACCEPTED

    def _inject(self, unit: float, ftype: float, instance: float) -> tuple[int, str]:
        if self.inject_fault is None or unit != mavlink.FAILURE_UNIT_SYSTEM_MOTOR:
            return modes.RESULT_UNSUPPORTED, ""
        if not math.isfinite(ftype) or int(ftype) not in FAILURE_TYPE_TO_FAULT:
            return modes.RESULT_UNSUPPORTED, ""
        if not math.isfinite(instance) or int(instance) not in range(5):
            return modes.RESULT_DENIED, "Failure injection: instance 0 (all) or 1..4"
        kind, magnitude = FAILURE_TYPE_TO_FAULT[int(ftype)]
        motors = range(1, 5) if int(instance) == 0 else (int(instance),)
        try:
            for i in motors:
                self.inject_fault(i, kind, magnitude)
        except ValueError as e:
            return modes.RESULT_FAILED, f"Failure injection failed: {e}"[:50]
        return modes.RESULT_ACCEPTED, f"Failure injected: motor {int(instance) or 'all'} {kind}"

    # ------------------------------------------------------------------ params
    def _param_index(self, param_id, index: int) -> int:
        table = self.fc.params.param_table()
        name = param_id.decode(errors="replace") if isinstance(param_id, bytes) else str(param_id)
        name = name.rstrip("\x00")
        if index is not None and 0 <= index < len(table):
            return index
        for i, (n, _) in enumerate(table):
            if n == name:
                return i
        return -1

    def _send_param(self, i: int) -> None:
        table = self.fc.params.param_table()
        if not 0 <= i < len(table):
            return
        name, value = table[i]
        self.mav.param_value_send(name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32, len(table), i)

    # ------------------------------------------------------------------ send
    def statustext(self, severity: int, text: str) -> None:
        self.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    def closing_stream(self):
        """The message that closes a state sample: ATTITUDE while it streams, else
        ATTITUDE_QUATERNION while that does, else None (nothing to wait on in lockstep)."""
        if self.intervals[ATTITUDE] is not None:
            return ATTITUDE
        if self.intervals[ATTITUDE_QUATERNION] is not None:
            return ATTITUDE_QUATERNION
        return None

    def emit(self, t: float, meas, landed: bool) -> bool:
        """Send every stream due at simulated time t (ATTITUDE last), in one datagram.
        -> True if the tick closed a state sample (closing_stream() was sent)."""
        self.t, self.meas, self.landed = t, meas, landed
        while self.fc.events:
            self.statustext(*self.fc.events.pop(0))
        eps = 1e-9
        closer = self.closing_stream()
        closed = False
        next_due = self.next_due
        sent = self._last_tick_ids = []
        for msg_id, interval in self.intervals.items():
            if interval is None or next_due[msg_id] > t + eps:
                continue
            self._send(msg_id, t)
            sent.append(msg_id)
            nd = next_due[msg_id] + interval
            next_due[msg_id] = nd if nd > t + eps else t + interval
            if msg_id == closer:
                closed = True
        self.batch.flush()     # the whole tick in one datagram, its closing message last
        return closed

    def repeat_tick(self) -> None:
        """Send the streams of the last emit() again, freshly packed (new sequence numbers and,
        signed, new signing timestamps) with the same vehicle time: the lockstep plant's first
        sample, repeated until a partner answers (sitl_plant/sim.py). The companion ignores a
        sample whose time it already has. A stream switched off since is not repeated."""
        for msg_id in self._last_tick_ids:
            if self.intervals[msg_id] is not None:
                self._send(msg_id, self.t)
        self.batch.flush()

    def _send(self, msg_id: int, t: float) -> None:
        mav, fc, m = self.mav, self.fc, self.meas
        ms, us = int(round(t * 1000.0)), int(round(t * 1e6))
        if msg_id == HEARTBEAT:
            status = (mavlink.MAV_STATE_CRITICAL if fc.failsafe and fc.armed else
                      mavlink.MAV_STATE_ACTIVE if fc.armed else mavlink.MAV_STATE_STANDBY)
            mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                               modes.base_mode_flags(fc.mode, fc.armed, fc.offboard_attitude()),
                               fc.mode.custom_mode, status)
        elif msg_id == AUTOPILOT_VERSION:
            mav.autopilot_version_send(CAPABILITIES, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)
        elif m is None:
            return
        elif msg_id == ATTITUDE:
            self._encode(ATTITUDE, ms, m.roll, m.pitch, m.yaw, *m.rates_frd)
        elif msg_id == ATTITUDE_QUATERNION:
            q = m.quat
            self._encode(ATTITUDE_QUATERNION, ms, q[0], q[1], q[2], q[3], *m.rates_frd)
        elif msg_id == LOCAL_POSITION_NED:
            self._encode(LOCAL_POSITION_NED, ms, *m.pos_ned, *m.vel_ned)
        elif msg_id == HIGHRES_IMU:
            a, g = m.accel_frd, m.rates_frd
            mav.highres_imu_send(us, a[0], a[1], a[2], g[0], g[1], g[2], 0.0, 0.0, 0.0,
                                 1013.25, 0.0, -m.pos_ned[2], 25.0, 0b111111)
        elif msg_id == SYS_STATUS:
            c = self.counters
            # gyro, accel, rate ctrl, attitude ctrl, motor outputs, and PX4's pre-arm check bit:
            # healthy when arming would be accepted (MAVSDK's health.is_armable reads it)
            sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                       | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                       | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
            health = sensors if fc.prearm_ok(self.landed) else sensors & ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
            mav.sys_status_send(sensors, sensors, health, 0, 50000, -1, -1, 0,
                                min(c["bad_data"], 65535), min(c["setpoints_rejected"], 65535),
                                min(c["setpoints_clamped"], 65535), min(c["wrong_target"], 65535),
                                min(c["commands_unsupported"], 65535))
        elif msg_id == EXTENDED_SYS_STATE:
            if self.landed:
                state = mavlink.MAV_LANDED_STATE_ON_GROUND
            elif fc.armed and fc.mode.behaviour() == "land":
                state = mavlink.MAV_LANDED_STATE_LANDING
            else:
                state = mavlink.MAV_LANDED_STATE_IN_AIR
            mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, state)
        elif msg_id == HOME_POSITION:
            h = self.home_ned
            mav.home_position_send(HOME_LAT_E7, HOME_LON_E7, HOME_ALT_MM, h[0], h[1], h[2],
                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, us)
        elif msg_id == ACTUATOR_OUTPUT_STATUS:
            self._encode(ACTUATOR_OUTPUT_STATUS, us, 0b1111, list(fc.out_throttle) + [0.0] * 28)
        elif msg_id in (ESC_INFO, ESC_STATUS):
            self._send_esc(msg_id, t, us)
        elif msg_id == ATTITUDE_TARGET:
            q_sp = fc.out_q_sp
            mask = 0 if q_sp is not None else 128
            r = fc.out_rate_sp
            mav.attitude_target_send(ms, mask, list(q_sp or (1.0, 0.0, 0.0, 0.0)), r[0], r[1], r[2],
                                     fc.out_controls[3])

    def _send_esc(self, msg_id: int, t: float, us: int) -> None:
        """ESC_INFO / ESC_STATUS from one ESC sample per tick (PX4 sends both from esc_status)."""
        if self.esc is None:
            return
        if self._esc_sample[0] != t:
            self._esc_sample = (t, self.esc())
            self._esc_counter += 1
            for i, f in enumerate(self._esc_sample[1].failure_flags):
                self._esc_errors[i] += 1 if f else 0
        e = self._esc_sample[1]
        if msg_id == ESC_STATUS:
            self.mav.send(esc_status(us, e.rpm, e.voltage_v, e.current_a))
        else:
            self.mav.send(esc_info(us, self._esc_counter, e.failure_flags, self._esc_errors,
                                   ESC_CONNECTION_TYPE_DSHOT))
