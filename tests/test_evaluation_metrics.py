"""flight_metrics on small logs written by the real writer, against hand-computed numbers."""
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.analysis import flight_metrics
from companion.analysis.metrics import (
    max_abs,
    nearest_indices,
    percentile,
    rms,
    tilt_deg,
    touchdown_speed,
    wrap_angle,
)
from companion.flightlog import FlightLogWriter, open_log, run_metadata

D = math.radians


def quat_roll(phi):
    return (math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0)


def make_log(path, samples, events=(), timing=()):
    """samples: list of dicts with t, roll, pitch, sp_roll, sp_pitch, pos, pos_d, phase,
    optional z/vz/tilt_roll (roll used for the quaternion)."""
    w = FlightLogWriter(path, run_metadata("scen", "ctl"))
    for s in samples:
        pos = s.get("pos", (0.0, 0.0, -2.0))
        w.vehicle_state(s["t"], quat_roll(s.get("q_roll", s["roll"])), (0, 0, 0), pos,
                        (0.0, 0.0, s.get("vz", 0.0)), (s["roll"], s["pitch"], 0.0))
        if "sp_roll" in s:
            w.setpoint(s.get("t_sp", s["t"]), s["sp_roll"], s["sp_pitch"], 0.0, 260.0,
                       s.get("pos_d", pos), (0, 0, 0), s.get("phase", "path"))
    for t, level, text in events:
        w.event(t, level, text)
    for t, period, compute, missed in timing:
        w.timing(t, period, compute, missed)
    w.close()
    return open_log(path)


def test_constant_roll_error_two_degrees(tmp_path):
    samples = [dict(t=i * 0.01, roll=-D(2.0), pitch=0.0, sp_roll=0.0, sp_pitch=0.0)
               for i in range(100)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["rms_roll_err_deg"] == pytest.approx(2.0)
    assert m["max_roll_err_deg"] == pytest.approx(2.0)
    assert m["rms_pitch_err_deg"] == pytest.approx(0.0)
    assert m["max_tilt_deg"] == pytest.approx(2.0)
    assert m["in_control"] and m["failed"] == []
    assert m["scenario"] == "scen" and m["controller"] == "ctl" and m["complete"]
    assert m["duration_s"] == pytest.approx(0.99)


def test_alternating_pitch_error_rms_and_max(tmp_path):
    # errors +1 deg, -3 deg alternating: RMS = sqrt((1 + 9) / 2) = sqrt(5), max 3
    samples = [dict(t=i * 0.01, roll=0.0, pitch=D(-1.0 if i % 2 == 0 else 3.0),
                    sp_roll=0.0, sp_pitch=0.0) for i in range(40)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["rms_pitch_err_deg"] == pytest.approx(math.sqrt(5.0))
    assert m["max_pitch_err_deg"] == pytest.approx(3.0)


def test_setpoints_are_matched_to_the_nearest_state_sample(tmp_path):
    # state roll alternates 0 / 10 deg every 10 ms; setpoints (always 0) are stamped 3 ms after
    # each state sample: nearest = the same sample, so the errors are 0, -10, 0, -10...
    samples = [dict(t=i * 0.01, t_sp=i * 0.01 + 0.003, roll=D(10.0 * (i % 2)), pitch=0.0,
                    sp_roll=0.0, sp_pitch=0.0) for i in range(20)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["rms_roll_err_deg"] == pytest.approx(math.sqrt(50.0))   # sqrt((0 + 100) / 2)
    assert m["max_roll_err_deg"] == pytest.approx(10.0)


def test_angle_error_wraps(tmp_path):
    samples = [dict(t=i * 0.01, roll=-math.pi + 0.01, pitch=0.0, sp_roll=math.pi - 0.01,
                    sp_pitch=0.0, q_roll=0.0) for i in range(5)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    # angles are float32 in the log: near pi they resolve 2.4e-7 rad = 1.4e-5 deg
    assert m["rms_roll_err_deg"] == pytest.approx(math.degrees(0.02), abs=5e-5)


def test_position_rms_only_in_path_phase(tmp_path):
    # takeoff: 1.0 m error (excluded from the RMS); path: 0.5 m (0.3, 0.4, 0); done: 2 m excluded
    samples = (
        [dict(t=i * 0.01, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="takeoff",
              pos=(0.0, 0.0, -1.0), pos_d=(0.0, 0.0, -2.0)) for i in range(10)]
        + [dict(t=0.1 + i * 0.01, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="path",
                pos=(1.3, 2.4, -2.0), pos_d=(1.0, 2.0, -2.0)) for i in range(30)]
        + [dict(t=0.4 + i * 0.01, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="done",
                pos=(0.0, 0.0, -2.0), pos_d=(0.0, 0.0, 0.0)) for i in range(5)]
    )
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["pos_rms_err_m"] == pytest.approx(0.5)
    assert m["max_pos_err_m"] == pytest.approx(0.5)
    assert m["in_control"]


def test_large_position_error_fails_and_says_where(tmp_path):
    samples = [dict(t=i * 0.01, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0,
                    pos=(0.0, 0.0, -2.0), pos_d=(3.5 if i >= 7 else 0.0, 0.0, -2.0))
               for i in range(10)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert not m["in_control"]
    assert m["failed"] == ["position error 3.50 m >= 3 m at t=0.07 s (path)"]


def test_tilt_over_60_fails(tmp_path):
    samples = [dict(t=i * 0.01, roll=D(70.0 if i == 5 else 0.0), pitch=0.0) for i in range(10)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["max_tilt_deg"] == pytest.approx(70.0)
    assert not m["in_control"] and m["failed"] == ["tilt 70.0 deg >= 60 deg at t=0.05 s"]


def test_hard_ground_impact_fails_soft_landing_passes(tmp_path):
    def descent(v):
        # from 0.5 m down at v m/s, sampled every 0.05 s, then on the ground (v = 0)
        out, z, t = [], -0.5, 0.0
        while z < 0.0:
            out.append(dict(t=t, roll=0.0, pitch=0.0, pos=(0.0, 0.0, z), vz=v))
            z += v * 0.05
            t += 0.05
        out += [dict(t=t + k * 0.05, roll=0.0, pitch=0.0, pos=(0.0, 0.0, 0.0), vz=0.0)
                for k in range(3)]
        return out
    hard = flight_metrics(make_log(tmp_path / "h.mcap", descent(2.5)))
    assert hard["touchdown_speed_mps"] == pytest.approx(2.5)
    assert not hard["in_control"] and hard["failed"][0].startswith("ground impact at 2.50 m/s")
    soft = flight_metrics(make_log(tmp_path / "s.mcap", descent(0.4)))
    assert soft["touchdown_speed_mps"] == pytest.approx(0.4) and soft["in_control"]


def test_fault_events_and_timing(tmp_path):
    samples = [dict(t=i * 0.01, roll=0.0, pitch=0.0) for i in range(3)]
    events = [(1.0, "INFO", "armed"), (35.0, "WARNING", "motor 2 gain fault 0.8"),
              (61.0, "ERROR", "offboard lost: failsafe land")]
    # compute times 1..100 ms: median 50.5 ms; p99 (linear) = 99 + 0.01 = 99.01 ms
    # missed is cumulative: one miss at i = 3, another at i = 50 -> 0,0,0,1,...,1,2,...,2
    timing = [(i * 0.004, 0.004, (i + 1) * 1e-3, (i >= 3) + (i >= 50)) for i in range(100)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples, events, timing))
    assert m["events"] == 3
    assert m["fault_events"] == [(35.0, "motor 2 gain fault 0.8"),
                                 (61.0, "offboard lost: failsafe land")]
    assert m["compute_median_ms"] == pytest.approx(50.5)
    assert m["compute_p99_ms"] == pytest.approx(99.01)
    assert m["period_median_ms"] == pytest.approx(4.0)
    assert m["missed_deadlines"] == 2 and m["timing_samples"] == 100


def test_empty_log_is_not_in_control(tmp_path):
    m = flight_metrics(make_log(tmp_path / "a.mcap", []))
    assert not m["in_control"] and m["failed"] == ["no vehicle state in the log"]
    assert math.isnan(m["rms_roll_err_deg"]) and m["missed_deadlines"] == 0


# ---- pure helpers ----------------------------------------------------------------------
def test_nearest_indices_hand_cases():
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([-5.0, 0.4, 0.6, 1.5, 1.9, 7.0])
    assert nearest_indices(t, q).tolist() == [0, 0, 1, 1, 2, 2]
    assert nearest_indices(np.array([3.0]), q).tolist() == [0] * 6


@given(st.lists(st.floats(-100, 100), min_size=1, max_size=30, unique=True),
       st.lists(st.floats(-200, 200), min_size=1, max_size=30))
def test_nearest_indices_is_nearest(ref, query):
    ref = np.sort(np.array(ref))
    query = np.array(query)
    k = nearest_indices(ref, query)
    best = np.min(np.abs(ref[None, :] - query[:, None]), axis=1)
    assert np.allclose(np.abs(ref[k] - query), best)


@given(st.floats(-50, 50))
def test_wrap_angle_range_and_equivalence(a):
    w = float(wrap_angle(a))
    assert -math.pi <= w < math.pi
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_tilt_from_quaternion():
    # 30 deg roll then any yaw: tilt stays 30 deg; pure yaw: 0
    phi, psi = D(30.0), D(75.0)
    # q = q_yaw * q_roll  ->  x = cos(psi/2) sin(phi/2), y = sin(psi/2) sin(phi/2)
    qx = math.cos(psi / 2) * math.sin(phi / 2)
    qy = math.sin(psi / 2) * math.sin(phi / 2)
    assert float(tilt_deg(qx, qy)) == pytest.approx(30.0)
    assert float(tilt_deg(0.0, 0.0)) == 0.0


def test_touchdown_speed_sample_before_entry():
    z = np.array([-1.0, -0.5, -0.2, 0.0, 0.0])
    vz = np.array([1.5, 1.5, 1.7, 0.0, 0.0])  # the sample at -0.2 (before the band) counts
    assert touchdown_speed(z, vz) == (1.7, 2)
    assert touchdown_speed(np.array([-2.0, -2.0]), np.array([3.0, 3.0])) == (0.0, None)


def test_pre_arm_idle_and_done_phases_do_not_count_in_angle_errors(tmp_path):
    # idle (pre-arm stream on the ground) and done carry a 5 deg error; the flown part 1 deg.
    samples = (
        [dict(t=i * 0.01, roll=D(5.0), pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="idle")
         for i in range(10)]
        + [dict(t=0.1 + i * 0.01, roll=D(1.0), pitch=0.0, sp_roll=0.0, sp_pitch=0.0,
                phase="path") for i in range(10)]
        + [dict(t=0.2 + i * 0.01, roll=D(5.0), pitch=0.0, sp_roll=0.0, sp_pitch=0.0,
                phase="done") for i in range(10)]
    )
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["rms_roll_err_deg"] == pytest.approx(1.0)
    assert m["max_roll_err_deg"] == pytest.approx(1.0)


def test_streaming_pass_equals_the_array_definitions(tmp_path):
    # setpoints off their state's tick (between two states, on the midpoint, before the first and
    # after the last state) exercise the streaming nearest-sample match against nearest_indices
    rng = np.random.default_rng(7)
    samples = []
    for i in range(400):
        t = 1.0 + i * 0.01
        off = (0.0, 0.004, 0.005, 0.007)[i % 4]
        samples.append(dict(t=t, roll=float(rng.normal(0, 0.05)), pitch=float(rng.normal(0, 0.05)),
                            sp_roll=float(rng.normal(0, 0.05)), sp_pitch=0.01, t_sp=t + off,
                            pos=tuple(rng.normal(0, 0.3, 3)), pos_d=(0.0, 0.0, -2.0),
                            phase=("takeoff", "path", "land", "idle")[i // 100]))
    samples[0]["t_sp"] = 0.5                                   # before the first state
    timing = [(i * 0.004, 0.004 + i * 1e-7, (i % 97) * 1e-5, i // 50) for i in range(300)]
    path = tmp_path / "a.mcap"
    log = make_log(path, samples, [(2.0, "WARNING", "motor 1 fault gain 0.8")], timing)
    streamed, in_memory = flight_metrics(path), flight_metrics(log)
    assert streamed.keys() == in_memory.keys()
    for key, v in streamed.items():
        if isinstance(v, float):
            assert v == pytest.approx(in_memory[key], nan_ok=True), key
        else:
            assert v == in_memory[key], key
    st = log.arrays("/vehicle/state", ["euler.roll", "pos_ned.x", "pos_ned.y", "pos_ned.z"])
    sp = log.arrays("/setpoint", ["roll_d", "pos_ned_d.x", "pos_ned_d.y", "pos_ned_d.z", "phase"])
    k = nearest_indices(st["t"], sp["t"])
    keep = ~np.isin(sp["phase"], ["idle", "done"])
    e_roll = np.degrees(wrap_angle(sp["roll_d"] - st["euler.roll"][k]))[keep]
    e_pos = np.sqrt(sum((sp[f"pos_ned_d.{a}"] - st[f"pos_ned.{a}"][k]) ** 2 for a in "xyz"))
    assert streamed["rms_roll_err_deg"] == pytest.approx(rms(e_roll), rel=1e-12)
    assert streamed["max_roll_err_deg"] == pytest.approx(max_abs(e_roll), rel=1e-12)
    assert streamed["pos_rms_err_m"] == pytest.approx(rms(e_pos[sp["phase"] == "path"]), rel=1e-12)
    tm = log.arrays("/timing", ["compute_s", "period_s"])
    assert streamed["compute_p99_ms"] == pytest.approx(percentile(tm["compute_s"], 99) * 1e3, abs=1e-4)
    assert streamed["period_median_ms"] == pytest.approx(percentile(tm["period_s"], 50) * 1e3, abs=1e-4)
    assert streamed["missed_deadlines"] == 5 and len(streamed["fault_events"]) == 1


def test_fault_windows_take_the_ten_seconds_after_each_announced_fault(tmp_path):
    # roll error 1 deg everywhere except 4 deg in [5, 6) s and 3 deg in [20, 21) s; faults at 5 s
    # (two motors, one fault) and 20 s; 0.1 s samples from 0 to 30 s
    def err(t):
        return 4.0 if 5.0 <= t < 6.0 else 3.0 if 20.0 <= t < 21.0 else 1.0
    samples = [dict(t=i * 0.1, roll=-D(err(i * 0.1)), pitch=0.0, sp_roll=0.0, sp_pitch=0.0)
               for i in range(301)]
    events = [(5.0, "WARNING", "SIM: motor 2 fault gain 0.8 at 5.00 s"),
              (5.0, "WARNING", "SIM: motor 3 fault gain 0.8 at 5.00 s"),
              (12.0, "INFO", "motor 1 fault cleared, info level"),          # not WARNING
              (20.0, "WARNING", "SIM: motor 1 fault loe 0.5 at 20.00 s")]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples, events))
    assert m["fault_times_s"] == pytest.approx([5.0, 20.0])
    w1, w2 = m["fault_windows"]
    # window 1: [5, 15): 10 samples of 4 deg, 90 of 1 deg
    assert w1["max_roll_err_deg"] == pytest.approx(4.0)
    assert w1["rms_roll_err_deg"] == pytest.approx(math.sqrt((10 * 16 + 90 * 1) / 100))
    assert w2["max_roll_err_deg"] == pytest.approx(3.0)
    assert w2["rms_roll_err_deg"] == pytest.approx(math.sqrt((10 * 9 + 90 * 1) / 100))
    assert m["fault_max_roll_err_deg"] == pytest.approx(4.0)
    assert m["fault_rms_roll_err_deg"] == pytest.approx(math.sqrt((160 + 90 + 90 + 90) / 200))
    assert m["fault_max_pitch_err_deg"] == pytest.approx(0.0)


def test_no_fault_no_windows(tmp_path):
    samples = [dict(t=i * 0.1, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0) for i in range(20)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert m["fault_times_s"] == [] and m["fault_windows"] == []
    assert math.isnan(m["fault_max_roll_err_deg"])


def test_ground_contact_in_the_path_phase_is_loss_of_control(tmp_path):
    samples = [dict(t=i * 0.1, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="path",
                    pos=(0.0, 0.0, -0.05 if i >= 6 else -2.0), pos_d=(0.0, 0.0, -2.0))
               for i in range(10)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples))
    assert not m["in_control"]
    assert "ground contact before landing at t=0.60 s (path)" in m["failed"]
    assert m["loss_of_control"] == ["ground contact before landing"]
    # the same heights in the land phase are a landing
    for s in samples:
        s["phase"] = "land"
    ok = flight_metrics(make_log(tmp_path / "b.mcap", samples))
    assert ok["in_control"] and ok["loss_of_control"] == []


def test_tilt_and_link_loss_are_named_kinds_of_loss_of_control(tmp_path):
    samples = [dict(t=i * 0.01, roll=D(70.0 if i == 5 else 0.0), pitch=0.0) for i in range(10)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples,
                                [(0.09, "ERROR", "flight end: link lost")]))
    assert m["loss_of_control"] == ["tilt", "link loss"]


def test_stale_state_holds_are_counted(tmp_path):
    samples = [dict(t=i * 0.1, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0) for i in range(10)]
    events = [(0.2, "WARNING", "state stale (0.10 s without a sample): holding level at thrust 262 N"),
              (0.5, "WARNING", "state stale (0.20 s without a sample): holding level at thrust 262 N"),
              (0.6, "INFO", "state samples resumed")]
    assert flight_metrics(make_log(tmp_path / "a.mcap", samples, events))["stale_holds"] == 2


def test_control_effort_and_time_saturated_count_airborne_samples_only(tmp_path):
    path = tmp_path / "m.mcap"
    w = FlightLogWriter(path, run_metadata("scen", "ctl"))
    # on the ground for t < 1 s (z = 0), then at 2 m; motor samples every 0.1 s
    for i in range(30):
        t = i * 0.1
        z = 0.0 if t < 1.0 else -2.0
        w.vehicle_state(t, (1.0, 0.0, 0.0, 0.0), (0, 0, 0), (0.0, 0.0, z), (0, 0, 0), (0, 0, 0))
        if t < 1.0:
            out = [0.0, 1.0, 0.0, 1.0]          # saturated but on the ground: not counted
        elif t < 2.0:
            out = [0.6, 0.4, 0.6, 0.4]          # differential 0.1 each
        else:
            out = [1.0, 0.5, 0.5, 0.5]          # motor 1 at full throttle: saturated
        w.motors(t + 0.001, out)
    w.close()
    m = flight_metrics(path)
    # 20 airborne samples: 10 of 0.1, 10 of sqrt(mean((0.375, -0.125 x3)^2)) = sqrt(0.046875)
    assert m["control_effort"] == pytest.approx(math.sqrt((10 * 0.01 + 10 * 0.046875) / 20))
    # saturated samples from 2.0 to 2.9 s: 9 gaps of 0.1 s to the next sample (the last has none)
    assert m["saturated_s"] == pytest.approx(0.9)


def test_touchdown_after_the_companions_own_landing_hand_over_is_not_a_loss(tmp_path):
    # duration reached at 0.5 s: the autopilot lands while the setpoints still say "path"
    samples = [dict(t=i * 0.1, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="path",
                    pos=(0.0, 0.0, -0.05 if i >= 6 else -2.0), pos_d=(0.0, 0.0, -2.0))
               for i in range(10)]
    events = [(0.5, "INFO", "flight duration 0.5 s reached: landing")]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples, events))
    assert m["in_control"] and m["loss_of_control"] == []
    late = [(0.65, "INFO", "flight duration 0.65 s reached: landing")]   # after the contact
    m = flight_metrics(make_log(tmp_path / "b.mcap", samples, late))
    assert m["loss_of_control"] == ["ground contact before landing"]


def test_position_error_after_the_hand_over_to_auto_land_is_not_a_loss(tmp_path):
    """AUTO.LAND lands where it is while the companion still logs the path it interrupted."""
    samples = [dict(t=i * 0.1, roll=0.0, pitch=0.0, sp_roll=0.0, sp_pitch=0.0, phase="path",
                    pos=(3.5 if i >= 6 else 0.0, 0.0, -2.0), pos_d=(0.0, 0.0, -2.0))
               for i in range(10)]
    m = flight_metrics(make_log(tmp_path / "a.mcap", samples,
                                [(0.5, "INFO", "flight duration 0.5 s reached: landing")]))
    assert m["in_control"] and m["loss_of_control"] == []
    m = flight_metrics(make_log(tmp_path / "b.mcap", samples,
                                [(0.65, "INFO", "flight duration 0.65 s reached: landing")]))
    assert m["loss_of_control"] == ["position error"]
    assert m["failed"] == ["position error 3.50 m >= 3 m at t=0.60 s (path)"]
