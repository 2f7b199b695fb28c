"""ESC telemetry (sitl_plant/esc.py) against hand-derived numbers; the propeller fault's signature;
ESC_INFO / ESC_STATUS decoded by a dialect generated from the MAVLink definitions."""
import math
import struct
from pathlib import Path

import pytest

from sitl_plant.airframe import load_airframe
from sitl_plant.esc import ESC_FAILURE_MOTOR_STUCK, bus_state, torque_constant_nm_a
from sitl_plant.scenario import scenario_from_mapping
from sitl_plant.vehicle import Vehicle

AF = load_airframe()
QUIET = {"esc": {"rpm": 0.0, "voltage_v": 0.0, "current_a": 0.0}}


def hovering(faults=(), sensors=QUIET):
    v = Vehicle(AF, scenario_from_mapping({"faults": list(faults), "sensors": sensors}))
    v._x[2] = -20.0
    v._on_ground = False
    w = AF.hover_speed_rad_s(AF.mass_kg)
    for i in range(13, 17):
        v._x[i] = w
    v.set_armed(True)
    v.set_throttle([AF.hover_throttle(AF.mass_kg)] * 4)
    return v


def test_esc_current_and_voltage_at_hover_by_hand():
    # hover: F = 26.8*9.8/4 = 65.66 N per rotor, c_T = 120/360.07^2 -> omega = 266.35 rad/s
    # tau = C_m omega^2 = 4.162e-5*266.35^2 = 2.9526 N m; K_t = 60/(2 pi 100) = 0.095493 N m/A
    # I_ph = 30.920 A; P = tau*omega + 0.05*I_ph^2 = 786.43 + 47.80 = 834.23 W per ESC
    # V^2 - (44.4 - 4*0.02*0.5) V + 0.02*4*834.23 = 0 -> V = 42.801 V; I = P/V + 0.5 = 19.99 A
    assert torque_constant_nm_a(100.0) == pytest.approx(0.095493, rel=1e-5)
    v = hovering()
    v.advance(0.1)
    e = v.esc_sample()
    w = AF.hover_speed_rad_s(AF.mass_kg)
    assert w == pytest.approx(266.35, abs=0.01)
    for rpm, volt, cur in zip(e.rpm, e.voltage_v, e.current_a):
        assert rpm == pytest.approx(266.35 * 60.0 / (2.0 * math.pi), abs=0.5)      # 2543.5 rpm
        assert volt == pytest.approx(42.801, abs=0.005)
        assert cur == pytest.approx(19.99, abs=0.01)
    assert e.failure_flags == (0, 0, 0, 0)


def test_bus_state_closed_form_balances():
    v, cur = bus_state((300.0, 0.0), (3.0, 0.0), 0.1, 0.05, 0.5, 40.0, 0.1)
    assert v == pytest.approx(40.0 - 0.1 * sum(cur), rel=1e-12)                     # V = V0 - R sum I
    assert cur[0] == pytest.approx((900.0 + 0.05 * 900.0) / v + 0.5, rel=1e-12)
    assert cur[1] == pytest.approx(0.5)


def test_spin_up_draws_the_rotor_inertia_torque():
    # J_m domega/dt: a step in throttle raises the current above the steady drag's
    v = hovering()
    v.advance(0.05)
    steady = v.esc_sample().current_a[0]
    v.set_throttle([AF.hover_throttle(AF.mass_kg) + 0.05] * 4)
    v.advance(0.002)
    assert v.esc_sample().current_a[0] > steady + 20.0   # 0.0212*(14.6/0.02) = 15 N m -> > 100 A


def test_propeller_loss_and_gain_fault_look_different():
    """Same commanded throttle: half a propeller keeps the rpm and halves the drag current;
    an ESC gain fault lowers the rpm with a current that still follows C_m omega^2."""
    prop = hovering([{"t": 0.0, "motors": [1], "kind": "propeller", "magnitude": 0.5}])
    gain = hovering([{"t": 0.0, "motors": [1], "kind": "gain", "magnitude": 0.8}])
    prop.advance(0.3)
    gain.advance(0.3)
    ep, eg = prop.esc_sample(), gain.esc_sample()
    kt = torque_constant_nm_a(AF.esc_motor_kv_rpm_per_v)

    def drag_coeff(e, i):   # shaft torque / omega^2 recovered from the telemetry (steady)
        w = e.rpm[i] * 2.0 * math.pi / 60.0
        p = (e.current_a[i] - AF.esc_no_load_current_a) * e.voltage_v[i]
        # P = C w^3 + R_w (C w^2/K_t)^2: solve the quadratic in C
        a, b = AF.esc_winding_resistance_ohm * w ** 4 / kt ** 2, w ** 3
        return (-b + math.sqrt(b * b + 4 * a * p)) / (2 * a)

    assert ep.rpm[0] == pytest.approx(ep.rpm[1], rel=1e-6)              # the ESC still turns it
    assert drag_coeff(ep, 0) == pytest.approx(0.5 * AF.drag_torque_coeff, rel=1e-3)
    assert ep.current_a[0] < 0.6 * ep.current_a[1]
    assert eg.rpm[0] < 0.9 * eg.rpm[1]                                   # slower ...
    assert drag_coeff(eg, 0) == pytest.approx(AF.drag_torque_coeff, rel=1e-3)   # ... same rotor
    assert prop.thrusts_n[0] == pytest.approx(0.5 * prop.thrusts_n[1], rel=1e-6)


def test_stopped_motor_is_flagged_stuck_and_noise_is_seeded():
    v = hovering([{"t": 0.0, "motors": [3], "kind": "off"}],
                 sensors={"esc": {"rpm": 20.0, "current_a": 0.2}})
    v.advance(0.5)
    e = v.esc_sample()
    assert e.failure_flags == (0, 0, ESC_FAILURE_MOTOR_STUCK, 0)
    assert e.rpm[2] == 0.0 and e.rpm[0] != e.rpm[1]                       # noisy, not identical
    w = hovering([{"t": 0.0, "motors": [3], "kind": "off"}],
                 sensors={"esc": {"rpm": 20.0, "current_a": 0.2}})
    w.advance(0.5)
    assert w.esc_sample() == e


def test_esc_messages_decode_with_a_dialect_generated_from_the_definitions(tmp_path):
    """pymavlink here lacks ESC_INFO/ESC_STATUS: generate them from MAVLink's field list
    (tests/data/esc_messages.xml) and decode what the plant packs (CRC extra, order, length)."""
    import importlib.util
    import sitl_plant.autopilot.mav as mv
    from pymavlink.generator import mavgen
    from sitl_plant.autopilot.esc_wire import esc_info, esc_status
    xml = Path(__file__).with_name("data") / "esc_messages.xml"
    out = tmp_path / "escdialect.py"
    opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=False)
    mavgen.mavgen(opts, [str(xml)])
    spec = importlib.util.spec_from_file_location("escdialect", out)
    d = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(d)
    tx = mv.mavlink.MAVLink(None, 1, 1)
    data = (esc_status(1_234_567, (2543.4, 2543.6, 0.0, 10.0), (42.8,) * 4, (20.0, 19.5, 0.5, -3.0)).pack(tx)
            + esc_info(1_234_567, 7, (0, 0, 32, 0), (0, 0, 3, 0), 5).pack(tx))
    rx = d.MAVLink(None)
    msgs = rx.parse_buffer(data)
    assert [m.get_type() for m in msgs] == ["ESC_STATUS", "ESC_INFO"]
    s, i = msgs
    assert s.time_usec == 1_234_567 and list(s.rpm) == [2543, 2544, 0, 10] and s.index == 0
    assert list(s.voltage) == pytest.approx([42.8] * 4) and list(s.current) == pytest.approx([20.0, 19.5, 0.5, -3.0])
    assert (i.counter, i.count, i.connection_type, i.info) == (7, 4, 5, 0b1111)
    assert list(i.failure_flags) == [0, 0, 32, 0] and list(i.error_count) == [0, 0, 3, 0]
    assert list(i.temperature) == [32767] * 4            # INT16_MAX: not supplied
    assert struct.calcsize("<Q4i4f4fB") == 57 and struct.calcsize("<Q4IH4H4h4B") == 46


def test_endpoint_streams_both_at_10_hz_over_udp():
    """PX4's onboard link streams ESC_INFO and ESC_STATUS at 10 Hz (mavlink_main.cpp); this
    pymavlink decodes neither (MAVLink_unknown, get_type UNKNOWN_290 / UNKNOWN_291). They start
    off unless asked for (esc_streams=True, or SET_MESSAGE_INTERVAL)."""
    from sitl_plant.autopilot.endpoint import MavlinkEndpoint
    from test_endpoint_link import Link
    lk = Link()
    try:
        lk.tick(0.0)
        lk.recv_all()
        assert lk.ep.intervals[290] is None and lk.ep.intervals[291] is None    # no esc source
        assert lk.command(511, 291, 0) == 3                                  # UNSUPPORTED then
        lk.ep = MavlinkEndpoint(lk.ep.conn, lk.fc, esc=lk.vehicle.esc_sample)
        assert lk.ep.intervals[290] is None                                  # off at the start
        assert lk.command(511, 290, 0) == 0 and lk.ep.intervals[290] == 0.1  # PX4's 10 Hz
        lk.ep = MavlinkEndpoint(lk.ep.conn, lk.fc, esc=lk.vehicle.esc_sample, esc_streams=True)
        got = []
        for k in range(100):                      # 1 s at 100 Hz
            lk.tick(k * 0.01)
            got.extend(lk.recv_all(0.05 if k == 0 else 0.002))
        got.extend(lk.recv_all(0.1))
        kinds = [m.get_type() for m in got]
        assert kinds.count("UNKNOWN_291") == 10 and kinds.count("UNKNOWN_290") == 10
        assert {m.get_msgId() for m in got if m.get_type().startswith("UNKNOWN_")} == {-2}
    finally:
        lk.gcs.close()
        lk.ep.conn.close()
