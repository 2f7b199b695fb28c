"""End to end: `python -m sitl_plant run --scenario hover --lockstep` as a separate process, driven
over real UDP on 127.0.0.1 by a small PD companion written here (pymavlink, MAVLink 2)."""
import math
import os
import select
import signal
import subprocess
import sys
import time

import pytest

from netutil import stop_process
from sitl_plant.autopilot.mav import force_mavlink2, mavlink, mavutil

MAX_WALL_S = 25.0
G, MASS, F_MAX, L_ARM = 9.8, 26.8, 120.0, 0.74 / math.sqrt(2.0)
HOVER = MASS * G / (4 * F_MAX)
RP_MAX = 2 * L_ARM * F_MAX
OFFBOARD_CUSTOM = 6 << 16
AUTO_LAND_CUSTOM = (4 << 16) | (6 << 24)


class Companion:
    """Receives the plant's streams; answers every ATTITUDE with a PD SET_ACTUATOR_CONTROL_TARGET."""

    def __init__(self):
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=191)
        force_mavlink2(self.conn)
        self.port = self.conn.port.getsockname()[1]
        self.answer = False
        self.z_sp = 0.0
        self.thrust_scale = 0.0
        self.last = {}
        self.stamps = {}          # msg type -> list of time_boot_ms / time_usec//1000
        self.acks = []
        self.texts = []
        self.heartbeats = []
        self.sim_ms = 0
        self.log = []             # (t_s, z, roll, pitch)

    def close(self):
        self.conn.close()

    def pump(self, wall_s=0.05):
        end = time.monotonic() + wall_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            select.select([self.conn.port], [], [], left)
            while True:
                data = self.conn.recv()
                if not data:
                    break
                for m in self.conn.mav.parse_buffer(data) or ():
                    self._handle(m)

    def _handle(self, m):
        t = m.get_type()
        self.last[t] = m
        if hasattr(m, "time_boot_ms"):
            self.stamps.setdefault(t, []).append(m.time_boot_ms)
            self.sim_ms = max(self.sim_ms, m.time_boot_ms)
        elif hasattr(m, "time_usec"):
            self.stamps.setdefault(t, []).append(m.time_usec // 1000)
        if t == "HEARTBEAT":
            self.heartbeats.append((self.sim_ms, m))
            self.stamps.setdefault(t, []).append(self.sim_ms)
        elif t == "COMMAND_ACK":
            self.acks.append(m)
        elif t == "STATUSTEXT":
            self.texts.append((m.severity, m.text))
        elif t == "ATTITUDE":
            lp = self.last.get("LOCAL_POSITION_NED")
            if lp is not None:
                self.log.append((m.time_boot_ms / 1000, lp.z, m.roll, m.pitch))
            if self.answer:
                self.send_controls(m, lp)

    def send_controls(self, att, lp, override=None):
        kp, kd = 2.28 * 36 / RP_MAX, 2.28 * 2 * 0.8 * 6 / RP_MAX
        roll = -kp * att.roll - kd * att.rollspeed
        pitch = -kp * att.pitch - kd * att.pitchspeed
        yaw = -1.0 * att.yaw - 1.0 * att.yawspeed
        thrust = 0.0
        if lp is not None:
            e, vz = lp.z - self.z_sp, lp.vz
            thrust = self.thrust_scale * HOVER * (1 + (1.5 * e + 2.0 * vz) / G)
            thrust /= max(0.5, math.cos(att.roll) * math.cos(att.pitch))
        controls = override or [roll, pitch, yaw, min(max(thrust, 0.0), 1.0)]
        self.conn.mav.set_actuator_control_target_send(att.time_boot_ms * 1000, 0, 1, 1, controls + [0.0] * 4)

    def command(self, cmd, *params, wall_s=5.0):
        params = list(params) + [0.0] * (7 - len(params))
        n = len(self.acks)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *params)
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.pump(0.02)
            for a in self.acks[n:]:
                if a.command == cmd:
                    return a.result
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def run_until(self, pred, wall_s):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.pump(0.02)
            if pred():
                return True
        return False

    def heartbeat(self):
        return self.heartbeats[-1][1]


def rate_hz(stamps_ms, t0_ms, t1_ms):
    n = sum(1 for s in stamps_ms if t0_ms <= s < t1_ms)
    return n / ((t1_ms - t0_ms) / 1000.0)


@pytest.fixture
def plant():
    comp = Companion()
    cmd = [sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--lockstep",
           "--connect", f"udpout:127.0.0.1:{comp.port}", "--duration", "120", "--lockstep-timeout", "1.0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        assert comp.run_until(lambda: comp.heartbeats, 10.0), "no HEARTBEAT from the plant"
        yield comp, proc
    finally:
        stop_process(proc)
        comp.close()


def stop(proc):
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=10)
    return proc.returncode, out, err


def test_heartbeat_streams_and_commands(plant):
    comp, proc = plant
    hb = comp.heartbeat()
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert (hb.custom_mode >> 16) & 0xFF == 3 and hb.system_status == mavlink.MAV_STATE_STANDBY
    assert hb.get_msgbuf()[0] == 253                               # MAVLink 2 on the wire
    ok = mavlink.MAV_RESULT_ACCEPTED
    assert comp.command(511, 30, 4000) == ok                       # ATTITUDE 250 Hz
    assert comp.command(511, 32, 10000) == ok                      # LOCAL_POSITION_NED 100 Hz
    assert comp.command(511, 105, -1) == ok                        # HIGHRES_IMU off
    assert comp.command(511, 375, 0) == ok                         # default 10 Hz
    assert comp.command(511, 9999, 1000) == mavlink.MAV_RESULT_UNSUPPORTED
    assert comp.command(31337) == mavlink.MAV_RESULT_UNSUPPORTED
    # OFFBOARD is refused before a setpoint stream exists
    assert comp.command(176, 1, 6, 0) not in (ok, mavlink.MAV_RESULT_UNSUPPORTED)
    assert comp.command(512, 148) == ok
    assert comp.run_until(lambda: "AUTOPILOT_VERSION" in comp.last, 3.0)
    assert comp.last["AUTOPILOT_VERSION"].capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    comp.conn.mav.timesync_send(0, 123456)
    comp.conn.mav.param_request_list_send(1, 1)
    assert comp.run_until(lambda: "TIMESYNC" in comp.last and "PARAM_VALUE" in comp.last, 3.0)
    assert comp.last["TIMESYNC"].ts1 == 123456 and comp.last["TIMESYNC"].tc1 >= 0
    comp.answer = True
    # stream setpoints (lockstep) for 4 simulated seconds and measure rates in simulated time
    t_start = comp.sim_ms
    comp.stamps.clear()
    assert comp.run_until(lambda: comp.sim_ms >= t_start + 4500, 15.0)
    t0, t1 = t_start + 500, t_start + 4500
    assert rate_hz(comp.stamps["ATTITUDE"], t0, t1) == pytest.approx(250, rel=0.02)
    assert rate_hz(comp.stamps["LOCAL_POSITION_NED"], t0, t1) == pytest.approx(100, rel=0.03)
    assert rate_hz(comp.stamps["ACTUATOR_OUTPUT_STATUS"], t0, t1) == pytest.approx(10, rel=0.1)
    assert rate_hz(comp.stamps["HEARTBEAT"], t0, t1) == pytest.approx(1, abs=0.26)
    assert "HIGHRES_IMU" not in comp.stamps
    code, out, err = stop(proc)
    assert code == 0, err
    assert "counters" in out and "speed" in out


def test_offboard_flight_bad_input_and_failsafe(plant):
    comp, proc = plant
    ok = mavlink.MAV_RESULT_ACCEPTED
    assert comp.command(511, 30, 4000) == ok
    assert comp.command(511, 32, 4000) == ok
    comp.answer = True
    assert comp.run_until(lambda: comp.sim_ms >= 1000, 10.0)       # stream >= 2 Hz first
    assert comp.command(176, 1, 6, 0) == ok                         # OFFBOARD accepted now
    comp.thrust_scale, comp.z_sp = 1.0, -2.0
    assert comp.command(400, 1) == ok                               # arm
    assert comp.run_until(lambda: comp.heartbeat().base_mode & 128, 5.0)
    hb = comp.heartbeat()
    assert hb.custom_mode == OFFBOARD_CUSTOM and hb.system_status == mavlink.MAV_STATE_ACTIVE
    t_arm = comp.sim_ms / 1000
    assert comp.run_until(lambda: comp.sim_ms / 1000 >= t_arm + 12.0, 20.0)
    hover = [r for r in comp.log if r[0] >= t_arm + 7.0]
    assert len(hover) > 1000
    assert all(abs(z + 2.0) < 0.25 for _, z, _, _ in hover)
    assert all(abs(r) < math.radians(3) and abs(p) < math.radians(3) for _, _, r, p in hover)
    # garbage bytes and a NaN setpoint: counted, nothing crashes, flight continues
    comp.conn.write(bytes(range(256)) + b"\xfd\x09garbage\xfe\x05junk")
    att = comp.last["ATTITUDE"]
    comp.send_controls(att, None, override=[float("nan"), 0.0, 0.0, 1.0])
    t_bad = comp.sim_ms / 1000
    assert comp.run_until(lambda: comp.sim_ms / 1000 >= t_bad + 2.0, 10.0)
    assert all(abs(z + 2.0) < 0.25 for t, z, _, _ in comp.log if t >= t_bad)
    assert comp.run_until(lambda: comp.last["SYS_STATUS"].errors_comm > 0
                          and comp.last["SYS_STATUS"].errors_count1 > 0, 5.0)
    # stop answering: lockstep times out (1 s wall), free-runs, offboard loss (1 s) -> land, disarm
    comp.answer = False
    assert comp.run_until(lambda: comp.heartbeat().system_status == mavlink.MAV_STATE_CRITICAL, 6.0)
    assert comp.heartbeat().custom_mode == AUTO_LAND_CUSTOM
    assert any(sev <= mavlink.MAV_SEVERITY_CRITICAL for sev, _ in comp.texts)
    assert comp.run_until(lambda: comp.last["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
                          and not comp.heartbeat().base_mode & 128, 12.0)
    assert comp.log[-1][1] > -0.05                                  # on the ground
    # setpoints coming back do not resume OFFBOARD
    comp.answer = True
    comp.run_until(lambda: False, 1.5)
    assert comp.heartbeat().custom_mode == AUTO_LAND_CUSTOM
    # failure injection (420, motor unit, OFF, motor 2): ACK, and the simulator announces the fault
    assert comp.command(420, mavlink.FAILURE_UNIT_SYSTEM_MOTOR, mavlink.FAILURE_TYPE_OFF, 2) == ok
    assert comp.run_until(lambda: any("SIM: motor 2 fault off" in t for _, t in comp.texts), 3.0)
    code, out, err = stop(proc)
    assert code == 0, err
    counters = dict(kv.split("=") for kv in out.split("counters ")[1].split())
    assert int(counters["bad_data"]) > 0 and int(counters["setpoints_rejected"]) >= 1
    assert int(counters["lockstep_timeouts"]) >= 1


@pytest.mark.parametrize("args", [["run", "--scenario", "no_such_scenario"], ["run", "--rate-hz", "abc"],
                                  ["run", "--connect", "bogus:xx"], ["fly"]])
def test_bad_cli_exits_2(args):
    p = subprocess.run([sys.executable, "-m", "sitl_plant"] + args, capture_output=True, text=True, timeout=20)
    assert p.returncode == 2
    assert "error" in p.stderr


@pytest.mark.parametrize("text, message", [
    ("400", "400 Hz is a 2.5 ms tick: use 500 or 333.333 Hz"),
    ("2000", "2000 Hz is a 0.5 ms tick: use 1000 Hz"), ("0", "must be a positive number")])
def test_tick_rates_without_a_whole_ms_period_are_refused(text, message):
    """Ticks are stamped in whole ms (time_boot_ms): other periods would jitter or repeat stamps."""
    from sitl_plant.cli import build_parser
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--rate-hz", text])
    p = subprocess.run([sys.executable, "-m", "sitl_plant", "run", "--rate-hz", text],
                       capture_output=True, text=True, timeout=20)
    assert p.returncode == 2 and message in p.stderr, p.stderr


@pytest.mark.parametrize("text, rate", [("1000", 1000.0), ("333.33", 1000.0 / 3), ("250", 250.0)])
def test_tick_rates_snap_to_a_whole_ms_period(text, rate):
    from sitl_plant.cli import build_parser
    assert build_parser().parse_args(["run", "--rate-hz", text]).rate_hz == rate
