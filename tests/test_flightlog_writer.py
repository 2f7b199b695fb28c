"""Flight-log writer: round trip through the reader, metadata, drop policy, log_path.
(Each channel decoded by its embedded schema alone: tests/test_flightlog_protobuf.py.)"""
import datetime as dt
import json
import math
import re
import struct

import pytest

from companion.flightlog import FlightLogError, FlightLogWriter, log_path, open_log, run_metadata
from companion.flightlog.schemas import LOG_LEVELS

AXES = {a: {"z1": 0.1, "z2": 0.2, "z3": 0.3, "nn": 0.4, "u": 0.5, "u_sat": 0.45, "u_obs": 0.44,
            "x_d": 0.05} for a in ("roll", "pitch", "yaw")}
STREAMS = {"/vehicle/state", "/setpoint", "/control/axes", "/command", "/motors", "/timing",
           "/tick", "/vehicle/pose", "/tf", "/events"}


def f32(x):
    """x as the float32 the log stores."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def write_flight(path, n=50, dt_s=0.004, **kw):
    """n ticks of every telemetry kind with known values; returns the writer (closed)."""
    w = FlightLogWriter(path, run_metadata("scenario1", "frbfnn-adrc", "a: 1\n"),
                        {"config.yaml": b"a: 1\n", "network.json": b"{}"}, **kw)
    for i in range(n):
        t = 10.0 + i * dt_s
        w.vehicle_state(t, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (1.0, 2.0, -3.0),
                        (0.4, 0.5, 0.6), (0.01 * i, -0.02, 0.5))
        w.setpoint(t, 0.03, -0.04, 0.5, 98.1, (1.0, 2.0, -3.5), (0.0, 0.0, 0.0), "path")
        w.control_axes(t, AXES)
        w.command(t, (0.5, -0.5, 0.1), 98.1, (0.01, -0.01, 0.02, 0.2), "actuator")
        w.motors(t, (0.2, 0.21, 0.22, 0.23))
        w.timing(t, dt_s, 0.0007, i // 2)
    w.event(10.0, "INFO", "armed")
    w.event(10.1, "warn", "fault reported: motor 2")
    w.close()
    return w


def test_round_trip_values_and_times(tmp_path):
    p = tmp_path / "f.mcap"
    w = write_flight(p)
    assert w.dropped == 0 and w.encode_errors == 0
    log = open_log(p)
    assert log.complete and log.problem is None
    assert set(log.topics()) == STREAMS
    assert log.count("/tick") == 50                 # one wide message per tick
    st = log.arrays("/vehicle/state", ["euler.roll", "pos_ned.z", "rates_frd.q", "quat.w"])
    assert len(st["t"]) == 50
    assert st["t"][0] == 10.0 and st["t"][-1] == pytest.approx(10.0 + 49 * 0.004, abs=1e-9)
    assert st["euler.roll"][7] == f32(0.07)
    assert st["pos_ned.z"][0] == -3.0 and st["rates_frd.q"][0] == f32(0.2)
    sp = log.arrays("/setpoint", ["pitch_d", "pos_ned_d.z", "vel_ned_d.x", "phase", "thrust_n"])
    assert sp["pitch_d"][0] == f32(-0.04) and sp["pos_ned_d.z"][0] == -3.5
    assert sp["vel_ned_d.x"][0] == 0.0
    assert sp["phase"][0] == "path" and sp["thrust_n"][0] == f32(98.1)
    ax = log.arrays("/control/axes", ["pitch.u_sat", "yaw.nn", "roll.u_obs", "roll.x_d"])
    assert ax["yaw.nn"][0] == f32(0.4) and ax["roll.u_obs"][0] == f32(0.44)
    # u_sat and x_d are stored once, as the command's torque and the setpoint's attitude
    assert ax["pitch.u_sat"][0] == f32(-0.5) and ax["roll.x_d"][0] == f32(0.03)
    cmd = log.arrays("/command", ["normalized.thrust", "torque_nm.roll", "mode", "thrust_n"])
    assert cmd["normalized.thrust"][0] == f32(0.2) and cmd["torque_nm.roll"][0] == 0.5
    assert cmd["mode"][0] == "actuator" and cmd["thrust_n"][0] == f32(98.1)
    assert log.arrays("/motors", ["outputs"])["outputs"][3].tolist() == [
        f32(x) for x in (0.2, 0.21, 0.22, 0.23)]
    assert log.arrays("/timing", ["missed"])["missed"][-1] == 24
    whole = dict(log.messages("/tick"))[10.0]
    assert set(whole) == {"state", "setpoint", "axes", "command", "motors", "timing"}
    ev = list(log.messages("/events"))
    assert [(m["level"], m["message"]) for _, m in ev] == [
        (LOG_LEVELS["INFO"], "armed"), (LOG_LEVELS["WARNING"], "fault reported: motor 2")]
    assert ev[1][1]["timestamp"] == {"sec": 10, "nsec": 100000000}


def test_metadata_and_attachments(tmp_path):
    p = tmp_path / "f.mcap"
    write_flight(p, n=2)
    log = open_log(p)
    assert log.metadata["run"]["scenario"] == "scenario1"
    assert log.metadata["run"]["controller"] == "frbfnn-adrc"
    assert "mcap_version" in log.metadata["run"] and "start_time" in log.metadata["run"]
    assert log.metadata["config"]["yaml"] == "a: 1\n"
    start_ns = int(log.metadata["wall_time"]["start_unix_ns"])   # metadata value, not a timing
    assert start_ns > 0
    assert log.attachments == {"config.yaml": b"a: 1\n", "network.json": b"{}"}


def test_attachment_added_at_close(tmp_path):
    p = tmp_path / "late.mcap"
    w = FlightLogWriter(p, run_metadata("s", "c"), {"config.yaml": b"a: 1\n"})
    w.vehicle_state(1.0, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (0, 0, 0))
    w.attach_at_close("network_adapted.json", b'{"w": [1]}')
    w.close()
    log = open_log(p)
    assert log.complete
    assert log.attachments == {"config.yaml": b"a: 1\n", "network_adapted.json": b'{"w": [1]}'}


def test_foxglove_pose_and_tf(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {}, display_rate_hz=2.0)  # a display sample each 0.5 s
    q = (math.cos(0.25), 0.0, 0.0, math.sin(0.25))  # yaw 0.5 rad
    w.vehicle_state(1.0, q, (0, 0, 0), (1.0, 2.0, -3.0), (0, 0, 0), (0, 0, 0.5))
    w.vehicle_state(1.5, q, (0, 0, 0), (1.0, 2.0, -3.0), (0, 0, 0), (0, 0, 0.5))
    w.vehicle_state(2.0, q, (0, 0, 0), (1.0, 2.0, -3.0), (0, 0, 0), (0, 0, 0.5))
    w.close()
    log = open_log(p)
    _, pose = next(log.messages("/vehicle/pose"))
    assert pose["frame_id"] == "ned"
    assert pose["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": -3.0}
    assert pose["pose"]["orientation"] == pytest.approx(
        {"x": 0.0, "y": 0.0, "z": math.sin(0.25), "w": math.cos(0.25)}, rel=1e-7)
    assert pose["timestamp"] == {"sec": 1, "nsec": 0}
    tfs = [m for _, m in log.messages("/tf")]
    body = [m for m in tfs if m["child_frame_id"] == "base_link"]
    enu = [m for m in tfs if m["parent_frame_id"] == "enu"]
    assert len(body) == 3 and all(m["parent_frame_id"] == "ned" for m in body)
    assert len(enu) == 2  # at t = 1.0 and again at 2.0 (repeated each vehicle second)
    # enu->ned rotation maps NED (1,0,0) north to ENU (0,1,0): check via q v q*
    r = enu[0]["rotation"]
    x, y, z, w_ = r["x"], r["y"], r["z"], r["w"]
    north_in_enu = (1 - 2 * (y * y + z * z), 2 * (x * y + w_ * z), 2 * (x * z - w_ * y))
    assert north_in_enu == pytest.approx((0.0, 1.0, 0.0))


def test_display_views_are_decimated(tmp_path):
    p = tmp_path / "f.mcap"
    with FlightLogWriter(p, {}) as w:                 # default 25 Hz
        for i in range(1000):                         # 1 s at 1 kHz
            w.vehicle_state(i * 1e-3, (1, 0, 0, 0), (0, 0, 0), (0, 0, -1), (0, 0, 0), (0, 0, 0))
    log = open_log(p)
    assert log.count("/vehicle/state") == 1000
    assert log.count("/vehicle/pose") == 25


def test_non_finite_values_stay_non_finite(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.setpoint(1.0, float("nan"), 0.0, float("-inf"), 1e300, None, None, "takeoff")
    w.close()
    log = open_log(p)
    (_, m), = log.messages("/setpoint")
    assert math.isnan(m["roll_d"]) and m["yaw_d"] == -math.inf and m["pos_ned_d"] is None
    assert m["thrust_n"] == math.inf        # beyond float32's range
    a = log.arrays("/setpoint", ["roll_d", "pos_ned_d.x"])
    assert math.isnan(a["roll_d"][0]) and math.isnan(a["pos_ned_d.x"][0])


def test_bad_sample_is_reported_not_fatal(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.motors(1.0, None)           # not a sequence
    w.motors(1.1, (0.1, 0.2, 0.3, 0.4))
    w.close()
    assert w.encode_errors == 1
    log = open_log(p)
    assert log.count("/motors") == 1
    (_, e), = log.messages("/events")
    assert e["level"] == LOG_LEVELS["ERROR"] and "motors" in e["message"]


def test_full_queue_drops_newest_ticks_counts_and_keeps_events(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {}, queue_size=1)
    n = 20000
    for i in range(n):
        w.timing(i * 1e-3, 1e-3, 1e-4, 0)
        if i % 1000 == 0:
            w.event(i * 1e-3, "INFO", f"e{i}")
    w.close()
    log = open_log(p)
    kept = log.count("/timing")
    assert w.dropped > 0                      # a writer cannot encode 20k items that fast
    assert kept + w.dropped == n              # every item is either written or counted
    t = log.arrays("/timing", [])["t"]
    assert t[0] == 0.0 and (t[1:] > t[:-1]).all()   # the first tick, then later ones, in order
    texts = [m["message"] for _, m in log.messages("/events")]
    assert [t for t in texts if t.startswith("e")] == [f"e{i}" for i in range(0, n, 1000)]
    drops = [t for t in texts if "dropped" in t]
    assert drops and sum(int(t.split("dropped ")[1].split()[0]) for t in drops) == w.dropped


def test_with_full_wait_a_full_ring_waits_for_the_writer_and_drops_nothing(tmp_path):
    """Lockstep (companion/flight.py): the loop waits for room instead of dropping a tick."""
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {}, queue_size=1, full_wait_s=5.0)
    n = 200                    # each waits for the writer process's next pass (~15 ms): keep it short
    for i in range(n):
        w.timing(i * 1e-3, 1e-3, 1e-4, 0)
    w.close()
    assert w.dropped == 0 and w.full_waits > 0          # a one-slot ring is full at almost every tick
    t = open_log(p).arrays("/timing", [])["t"]
    assert len(t) == n and (t[1:] > t[:-1]).all()


def test_close_is_idempotent_and_context_manager(tmp_path):
    p = tmp_path / "f.mcap"
    with FlightLogWriter(p, {}) as w:
        w.event(0.0, 3, "x")
    w.close()
    assert open_log(p).complete


def test_cannot_create_raises_naming_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(FlightLogError, match="file/sub/x.mcap"):
        FlightLogWriter(blocker / "sub" / "x.mcap", {})


def test_invalid_arguments(tmp_path):
    with pytest.raises(ValueError, match="flush_interval_s"):
        FlightLogWriter(tmp_path / "a.mcap", {}, flush_interval_s=0)
    with pytest.raises(ValueError, match="display_rate_hz"):
        FlightLogWriter(tmp_path / "a.mcap", {}, display_rate_hz=0)


def test_log_path_format_and_no_overwrite(tmp_path):
    now = dt.datetime(2024, 5, 6, 7, 8, 9)
    p = log_path(tmp_path, "scenario 3", "frbfnn-adrc", now=now)
    assert p == tmp_path / "20240506-070809_scenario-3_frbfnn-adrc.mcap"
    p.write_bytes(b"")
    p2 = log_path(tmp_path, "scenario 3", "frbfnn-adrc", now=now)
    assert p2 == tmp_path / "20240506-070809_scenario-3_frbfnn-adrc-1.mcap"


def test_run_metadata_is_all_strings():
    md = run_metadata("s", "c", "x: 1", extra={"seed": 3}, now=dt.datetime(2024, 1, 1))
    assert md["run"]["seed"] == "3" and md["config"] == {"yaml": "x: 1"}
    assert all(isinstance(v, str) for rec in md.values() for v in rec.values())
    json.dumps(md)


# ---- property tests --------------------------------------------------------------------
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=30, deadline=None)
@given(vals=st.lists(_any_float, min_size=7, max_size=7),
       t=st.floats(0.0, 1e6, allow_nan=False), phase=st.text(max_size=20))
def test_any_floats_round_trip(tmp_path_factory, vals, t, phase):
    p = tmp_path_factory.mktemp("rt") / "f.mcap"
    w = FlightLogWriter(p, {})
    w.setpoint(t, vals[0], vals[1], vals[2], vals[3], vals[4:7], None, phase)
    w.close()
    log = open_log(p)
    a = log.arrays("/setpoint", ["roll_d", "pitch_d", "yaw_d", "thrust_n",
                                 "pos_ned_d.x", "pos_ned_d.y", "pos_ned_d.z", "phase"])
    assert a["t"][0] == pytest.approx(t, abs=1e-9)
    got = [a[k][0] for k in ("roll_d", "pitch_d", "yaw_d", "thrust_n",
                             "pos_ned_d.x", "pos_ned_d.y", "pos_ned_d.z")]
    for v, g in zip(vals, got):
        if math.isnan(v):
            assert math.isnan(g)
        elif abs(v) > 3.4028234663852886e38:           # beyond float32: inf, or its max
            assert g in (math.copysign(math.inf, v), math.copysign(3.4028234663852886e38, v))
        else:
            assert g == f32(v)
    assert a["phase"][0] == phase


@given(st.text(max_size=30), st.text(max_size=30))
def test_log_path_names_are_file_safe(scenario, controller):
    p = log_path("/nonexistent-dir", scenario, controller, now=dt.datetime(2024, 1, 2, 3, 4, 5))
    assert p.parent.as_posix() == "/nonexistent-dir"
    assert re.fullmatch(r"20240102-030405_[A-Za-z0-9.\-]+_[A-Za-z0-9.\-]+\.mcap", p.name)


# ---- the logging calls' edges (issue 12, third pass) ---------------------------------------
def test_run_metadata_keys():
    md = run_metadata("s", "c", now=dt.datetime(2024, 1, 1, 12, 0))
    assert set(md["run"]) == {"scenario", "controller", "start_time", "frbfnn_flight_version",
                              "python_version", "pymavlink_version", "mcap_version", "numpy_version"}
    assert md["run"]["start_time"] == "2024-01-01T12:00:00" and md["config"] == {"yaml": ""}
    import platform
    assert md["run"]["python_version"] == platform.python_version()


def test_event_levels_by_name_and_number(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    for level in ("debug", "warn", "ERR", "critical", "bogus", 2, 5, 6, -1):
        w.event(1.0, level, str(level))
    w.close()
    assert [(m["message"], m["level"]) for _, m in open_log(p).messages("/events")] == [
        ("debug", 1), ("warn", 3), ("ERR", 4), ("critical", 5), ("bogus", 0), ("2", 2), ("5", 5),
        ("6", 0), ("-1", 0)]


def test_axes_present_by_mask_with_their_own_values(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.vehicle_state(1.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                    (0.0, 0.0, 0.0))
    w.control_axes(2.0, {"pitch": {"z1": 0.25, "nn": 0.5}, "yaw": {"z1": -0.75}})  # first of its tick
    w.control_axes(3.0, {"roll": {"z1": 1.0}, "pitch": {"z1": 2.0}, "yaw": {"z1": 4.0, "u_obs": 8.0}})
    w.close()
    assert w.encode_errors == 0
    ticks = dict(open_log(p).messages("/tick"))
    assert ticks[1.0]["axes"] is None and ticks[1.0]["state"]["quat"]["w"] == 1.0
    a2 = ticks[2.0]["axes"]
    assert a2["roll"] is None and (a2["pitch"]["z1"], a2["pitch"]["nn"]) == (0.25, 0.5)
    assert a2["yaw"]["z1"] == -0.75 and math.isnan(a2["yaw"]["z2"]) and math.isnan(a2["pitch"]["u"])
    a3 = ticks[3.0]["axes"]
    assert (a3["roll"]["z1"], a3["pitch"]["z1"], a3["yaw"]["z1"], a3["yaw"]["u_obs"]) == (1.0, 2.0, 4.0, 8.0)


def test_each_kind_may_open_its_tick_and_a_bad_sample_of_any_kind_is_skipped(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.command(1.0, (0.5, 0.25, 0.125), 10.0, (0.1, 0.2, 0.3, 0.4), "torque")   # first of tick 1
    w.timing(2.0, 0.004, 0.001, 3)                                               # first of tick 2
    w.setpoint(3.0, 0.1, 0.2, 0.3, 4.0, None, None, "hover")
    w.timing(3.0, None, 0.001, 3)                                                # bad: None period
    w.command(3.0, None, 10.0, (0.1, 0.2, 0.3, 0.4), "torque")                   # bad: no torque
    w.timing(4.0, 0.5, 0.25, 1)
    w.close()
    assert w.encode_errors == 2
    log = open_log(p)
    ticks = dict(log.messages("/tick"))
    assert ticks[1.0]["command"]["torque_nm"] == {"roll": 0.5, "pitch": 0.25, "yaw": 0.125}
    assert ticks[1.0]["command"]["mode"] == "torque" and ticks[2.0]["timing"]["missed"] == 3
    assert ticks[3.0]["timing"] is None and ticks[3.0]["command"] is None and ticks[3.0]["setpoint"]["phase"] == "hover"
    assert ticks[4.0]["timing"] == {"period_s": 0.5, "compute_s": 0.25, "missed": 1}
    (_, e), = log.messages("/events")                 # the first bad sample is reported, once
    assert e["level"] == LOG_LEVELS["ERROR"] and e["message"].startswith("flight log: cannot encode timing sample: ")


def test_messages_written_is_what_the_file_holds(tmp_path):
    p = tmp_path / "f.mcap"
    w = write_flight(p, n=20)
    from mcap.reader import make_reader
    with open(p, "rb") as f:
        n = make_reader(f).get_summary().statistics.message_count
    assert w.messages_written == n and n >= 20 + 2      # 20 ticks, 2 events, the display views


def test_fast_compression_is_another_file_with_the_same_content(tmp_path):
    sizes, content = {}, {}
    for c in ("small", "fast"):
        p = tmp_path / f"{c}.mcap"
        write_flight(p, n=400, compression=c, flush_interval_s=600.0)   # one chunk: no wall-clock cut
        sizes[c] = p.stat().st_size
        content[c] = [m for m in open_log(p).messages("/tick")]
    assert content["small"] == content["fast"]
    assert sizes["small"] < sizes["fast"]                # the optimal parser packs tighter


def test_a_full_ring_writes_dropped_ticks_to_the_scratch_slot_only(tmp_path):
    # queue of 2 slots; the writer process is kept from draining by sending faster than it reads:
    # whatever it keeps must be intact (no dropped tick overwrites a pending one)
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {}, queue_size=2)
    for i in range(3000):
        w.vehicle_state(i * 1e-3, (1.0, 0.0, 0.0, float(i)), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                        (0.0, 0.0, 0.0), (0.0, 0.0, float(i)))
        w.timing(i * 1e-3, 1e-3, 1e-4, i)
    w.close()
    assert w.encode_errors == 0 and w.dropped > 0
    ticks = list(open_log(p).messages("/tick"))
    assert len(ticks) + w.dropped == 3000
    for t, m in ticks:                                   # every kept tick is its own, whole
        i = m["timing"]["missed"]
        assert t == pytest.approx(i * 1e-3) and m["state"]["quat"]["z"] == float(i)
        assert m["state"]["euler"]["yaw"] == float(i)


def test_a_none_value_in_an_axis_is_nan_and_keeps_the_rest(tmp_path):
    # the loop's diagnostics are floats; a None (e.g. a controller without a network) must not
    # lose the sample: struct's 'd' refuses None with struct.error, the fallback makes it NaN
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.control_axes(1.0, {"roll": {"z1": 0.5, "nn": None}, "pitch": {"z1": None, "u": 2.0},
                         "yaw": {"z2": None, "u_obs": 4.0}})
    w.control_axes(2.0, {"pitch": {"z1": None}, "yaw": {"z1": 1.5}})
    w.close()
    assert w.encode_errors == 0
    ticks = dict(open_log(p).messages("/tick"))
    a = ticks[1.0]["axes"]
    assert a["roll"]["z1"] == 0.5 and math.isnan(a["roll"]["nn"])
    assert math.isnan(a["pitch"]["z1"]) and a["pitch"]["u"] == 2.0
    assert math.isnan(a["yaw"]["z2"]) and a["yaw"]["u_obs"] == 4.0
    b = ticks[2.0]["axes"]
    assert b["roll"] is None and math.isnan(b["pitch"]["z1"]) and b["yaw"]["z1"] == 1.5


def test_a_second_sample_of_a_kind_at_the_same_time_is_another_tick(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.timing(1.0, 0.5, 0.25, 1)
    w.command(1.0, (0.5, 0.0, 0.0), 1.0, (0.0, 0.0, 0.0, 0.0), "torque")
    w.command(1.0, (0.25, 0.0, 0.0), 1.0, (0.0, 0.0, 0.0, 0.0), "torque")
    w.close()
    assert w.encode_errors == 0
    ticks = list(open_log(p).messages("/tick"))
    assert [t for t, _ in ticks] == [1.0, 1.0]
    assert [m["command"]["torque_nm"]["roll"] for _, m in ticks] == [0.5, 0.25]
    assert ticks[0][1]["timing"]["missed"] == 1 and ticks[1][1]["timing"] is None


def test_a_bad_command_is_reported_with_its_exception(tmp_path):
    p = tmp_path / "f.mcap"
    w = FlightLogWriter(p, {})
    w.command(1.0, None, 1.0, (0.0, 0.0, 0.0, 0.0), "torque")
    w.close()
    (_, e), = open_log(p).messages("/events")
    assert e["message"].startswith("flight log: cannot encode command sample: TypeError(")


def test_max_bytes_stops_the_log_as_a_full_disk_does_and_says_where_it_ends(tmp_path):
    import time
    path = tmp_path / "capped.mcap"
    errors = []
    w = FlightLogWriter(path, run_metadata("s", "c"), max_bytes=60_000, flush_interval_s=0.02,
                        on_error=errors.append)
    for i in range(200_000):                 # until the kernel refuses a write (EFBIG)
        t = 1.0 + i / 250.0
        w.vehicle_state(t, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (i * 1e-3, 0.0, -1.0),
                        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        w.setpoint(t, 0.0, 0.0, 0.0, 10.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), "path")
        if i % 50 == 0:
            time.sleep(0.005)                # let the flush deadlines pass
        if w.failed:
            break
    assert w.failed and errors and "File too large" in errors[0]
    with pytest.raises(FlightLogError, match="File too large"):
        w.close()
    assert path.stat().st_size <= 60_000
    held = [t for t, _ in open_log(path).messages("/vehicle/state")]
    assert held and max(held) >= w.stopped_t_s       # the file holds at least up to it


def test_max_bytes_must_not_be_negative(tmp_path):
    with pytest.raises(ValueError, match="max_bytes must be >= 0"):
        FlightLogWriter(tmp_path / "x.mcap", run_metadata("s", "c"), max_bytes=-1)
