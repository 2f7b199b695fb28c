"""The loop's running summary of a flight (companion/flight_summary.py) against the log-based
metrics (companion/analysis/metrics.py) and hand-computed numbers; `with_loop_record`, the
choice between the log's row and the loop's."""
import math

import pytest

from companion.analysis import flight_metrics
from companion.flight_summary import (FAULT_WINDOW_S, RECENT_PAIRS, FlightSummary,
                                      log_stopped_text, with_loop_record)
from companion.flightlog import FlightLogWriter, open_log, run_metadata

RATE_HZ = 100.0
FAULT_T = 2.0
FAULT_TEXT = "SIM: motor 2 fault gain 0.80"


def _tick(i: int):
    """A synthetic flight, one tick: take-off to 2 m, a wobble after the fault, a landing that
    touches down at 0.4 m/s. (t, roll, pitch, quat, pos, vel, roll_d, pitch_d, ref, phase, motors)."""
    t = 1.0 + i / RATE_HZ
    tm = t - 1.0
    phase = "takeoff" if tm < 1.0 else "path" if tm < 5.0 else "land"
    z = -min(2.0, 2.0 * tm) if tm < 5.0 else -max(0.0, 2.0 - 0.4 * (tm - 5.0))
    vz = 0.4 if tm >= 5.0 and z < 0.0 else 0.0
    wob = 0.1 * math.sin(7.0 * tm) if t >= FAULT_T + 0.3 else 0.01 * math.sin(3.0 * tm)
    roll, pitch = wob, -0.5 * wob
    half = 0.5 * roll
    quat = (math.cos(half), math.sin(half), 0.0, 0.0)     # roll only: tilt = |roll|
    pos, vel = (0.1 * tm, 0.0, z), (0.0, 0.0, vz)
    ref = (0.1 * tm + 0.05, 0.0, z - 0.02)
    motors = (0.5 + wob, 0.5 - wob, 0.5, 0.5) if z < -0.1 else (0.0, 0.0, 0.0, 0.0)
    return t, roll, pitch, quat, pos, vel, 0.0, 0.0, ref, phase, motors


N_TICKS = int(10.5 * RATE_HZ)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A recorded flight (a real MCAP through the writer process) with a motor fault."""
    path = tmp_path_factory.mktemp("log") / "flight.mcap"
    w = FlightLogWriter(path, run_metadata("synthetic", "adrc"))
    for i in range(N_TICKS):
        t, roll, pitch, quat, pos, vel, rd, pd, ref, phase, motors = _tick(i)
        w.vehicle_state(t, quat, (0.0, 0.0, 0.0), pos, vel, (roll, pitch, 0.0))
        w.setpoint(t, rd, pd, 0.0, 20.0, ref, (0.0, 0.0, 0.0), phase)
        w.motors(t, motors)
    w.event(FAULT_T, "WARNING", FAULT_TEXT)
    w.event(FAULT_T + 0.2, "WARNING", FAULT_TEXT.replace("2", "3", 1))   # merged: one fault
    w.event(5.9, "INFO", "state stale (0.10 s without a sample): holding level at thrust 20 N")
    w.event(10.5, "INFO", "flight end: duration reached")
    w.close()
    return path


def _summary_from_log(path, event_delay_ticks: int) -> FlightSummary:
    """Feed a summary as the loop does: per tick its state, setpoint, motors as the log holds
    them; each event `event_delay_ticks` ticks after its time (link events come in batches)."""
    log = open_log(path)
    states = list(log.messages("/vehicle/state"))
    sps = dict(log.messages("/setpoint"))
    mot = dict(log.messages("/motors"))
    events = sorted(log.messages("/events"), key=lambda e: e[0])
    s = FlightSummary()
    k = 0
    for i, (t, m) in enumerate(states):
        s.state(t, m["euler"]["roll"], m["euler"]["pitch"], m["quat"]["x"], m["quat"]["y"],
                m["pos_ned"]["x"], m["pos_ned"]["y"], m["pos_ned"]["z"], m["vel_ned"]["z"])
        sp = sps[t]
        s.setpoint(t, sp["roll_d"], sp["pitch_d"], *(sp["pos_ned_d"][a] for a in "xyz"), sp["phase"])
        s.motors(t, mot[t]["outputs"])
        late = states[max(0, i - event_delay_ticks)][0]
        while k < len(events) and events[k][0] <= late:
            s.event(events[k][0], events[k][1]["level"], events[k][1]["message"])
            k += 1
    for t, e in events[k:]:
        s.event(t, e["level"], e["message"])
    return s


@pytest.mark.parametrize("delay", [0, 64, RECENT_PAIRS - 10])
def test_the_running_summary_equals_the_log_metrics_of_a_recorded_flight(recorded, delay):
    log = flight_metrics(recorded)
    own = _summary_from_log(recorded, delay).result("no vehicle state in the log")
    assert log["fault_times_s"] == [FAULT_T]
    assert math.isfinite(log["fault_max_roll_err_deg"]) and log["stale_holds"] == 1
    for k, v in own.items():     # the same numbers (the log's RMS sums in numpy's order: 1 ulp)
        assert (v == log[k] or (isinstance(v, float) and math.isnan(v) and math.isnan(log[k]))
                or v == pytest.approx(log[k], rel=1e-12)), k


def test_hand_computed_numbers():
    s = FlightSummary()
    # two ticks airborne, one in the ground band: touchdown 0.3 m/s (the sample before entry)
    for t, z, vz, roll in ((1.0, -1.0, 0.3, 0.0), (1.1, -0.5, 0.2, math.radians(10.0)),
                           (1.2, -0.05, 0.1, 0.0)):
        q = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
        s.state(t, roll, 0.0, q[1], q[2], 0.0, 0.0, z, vz)
        s.setpoint(t, 0.0, 0.0, 0.0, 0.0, z - 0.4 if t < 1.15 else z, "path" if t < 1.15 else "land")
    s.event(1.3, "INFO", "flight end: mission complete")
    m = s.result()
    assert m["touchdown_speed_mps"] == pytest.approx(0.2)
    assert m["max_tilt_deg"] == pytest.approx(10.0)
    assert m["max_roll_err_deg"] == pytest.approx(10.0)
    assert m["rms_roll_err_deg"] == pytest.approx(math.sqrt(100.0 / 3.0))
    assert m["max_pos_err_m"] == pytest.approx(0.4) and m["pos_rms_err_m"] == pytest.approx(0.4)
    assert m["in_control"] and m["failed"] == [] and m["end_reason"] == "mission complete"
    assert math.isnan(m["fault_max_roll_err_deg"])          # no fault: no window


def test_a_fault_window_counts_the_pairs_after_the_fault_only():
    s = FlightSummary()
    for i in range(30):                                     # 1 Hz pairs, roll error = i deg
        t = float(i)
        s.state(t, math.radians(-i), 0.0, 0.0, 0.0, 0.0, 0.0, -2.0, 0.0)
        s.setpoint(t, 0.0, 0.0, 0.0, 0.0, -2.0, "path")
        if i == 7:
            s.event(5.0, "WARNING", "SIM: motor 1 fault")   # arrives 2 s late
    m = s.result()
    window = [float(i) for i in range(5, 5 + int(FAULT_WINDOW_S))]   # t = 5 .. 14
    assert m["fault_max_roll_err_deg"] == pytest.approx(14.0)
    assert m["fault_rms_roll_err_deg"] == pytest.approx(math.sqrt(sum(x * x for x in window) / 10))


def test_tilt_beyond_60_deg_is_lost_control_and_no_state_is_not_in_control():
    s = FlightSummary()
    a = math.radians(61.0)
    s.state(1.0, a, 0.0, math.sin(a / 2), 0.0, 0.0, 0.0, -3.0, 0.0)
    m = s.result()
    assert not m["in_control"] and m["loss_of_control"] == ["tilt"]
    empty = FlightSummary().result("no vehicle state reached the loop")
    assert not empty["in_control"] and empty["failed"] == ["no vehicle state reached the loop"]


def test_with_loop_record_takes_the_loops_row_when_the_log_stopped():
    own = FlightSummary()
    own.state(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0)
    own = own.result()
    log = {"in_control": False, "failed": ["no vehicle state in the log"], "duration_s": 0.0,
           "compute_median_ms": 0.1}
    m = with_loop_record(log, own, True, 3.25)
    assert m["in_control"] and m["failed"] == [] and m["compute_median_ms"] == 0.1
    assert log_stopped_text(m) == "log stopped at t=3.250 s: results from the loop's own record"
    unreadable = with_loop_record(None, own, False)
    assert unreadable["results_from"] == "loop" and log_stopped_text(unreadable).startswith(
        "log unreadable")
    assert log_stopped_text(with_loop_record(log, own, True, None)) == (
        "log stopped before its first tick: results from the loop's own record")
    whole = with_loop_record({"in_control": True, "failed": []}, {**own, "in_control": False,
                             "failed": ["tilt 61.0 deg"], "loss_of_control": ["tilt"]}, False)
    assert not whole["in_control"] and whole["failed"] == ["tilt 61.0 deg"]  # both must agree
    assert log_stopped_text(whole) == ""
