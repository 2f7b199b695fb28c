"""End to end: the loop's own record of a flight (companion/flight_summary.py) and the honest
report when the flight log stops (issue 20 item 7).

Real flights: the plant a separate process on real UDP, the log a real MCAP file. The log is
stopped by the product's own bound, log.max_mb: the writer process's RLIMIT_FSIZE makes the
kernel refuse the write (EFBIG), the same path as a full disk (ENOSPC), no mock.
"""
import io
import math

import pytest

from companion.analysis import flight_metrics
from companion.config import load_config
from companion.flight import EXIT_OK, fly_sitl
from companion.flight_summary import LOOP_RECORD_NOTE
from companion.flightlog import open_log

# the numbers the results row and the verdict are made of
ROW_KEYS = ("duration_s", "rms_roll_err_deg", "rms_pitch_err_deg", "max_roll_err_deg",
            "max_pitch_err_deg", "pos_rms_err_m", "max_pos_err_m", "max_tilt_deg",
            "touchdown_speed_mps", "control_effort", "saturated_s", "stale_holds",
            "fault_rms_roll_err_deg", "fault_rms_pitch_err_deg", "fault_max_roll_err_deg",
            "fault_max_pitch_err_deg")
# a motor fault 3 s after the start: a fault window inside a short flight
FAULT_SCENARIO = """name: hover-fault
description: hover with a 20 % gain fault on motor 2 at 3 s (test)
duration_s: 20
initial: {pos_ned: [0, 0, 0], yaw_deg: 0}
faults:
  - {t: 3, motors: [2], kind: gain, magnitude: 0.8}
"""


def _cfg(tmp_path, **extra):
    return load_config(None, {"loop.mode": "lockstep", "log.dir": str(tmp_path),
                              "flight.mission": "hover-step", "controller.name": "adrc",
                              "loop.rate_hz": 250.0, "flight.duration_s": 4.0, **extra})


def _fly(tmp_path, scenario="hover", **extra):
    out, err = io.StringIO(), io.StringIO()
    r = fly_sitl(_cfg(tmp_path, **extra), scenario, out=out, err=err)
    return r, out.getvalue(), err.getvalue()


def _same(a, b) -> bool:
    """Equal up to the log's float32 storage (NaN equals NaN: no fault window on either side)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == pytest.approx(b, rel=1e-5, abs=1e-6)


def test_the_loops_record_of_a_faulted_flight_equals_the_logs_metrics(tmp_path):
    sc = tmp_path / "hover_fault.yaml"
    sc.write_text(FAULT_SCENARIO)
    r, out, err = _fly(tmp_path, str(sc))
    assert r.steps > 1000 and r.log_path.exists(), out + err     # flown (the verdict may be NO:
    log = flight_metrics(r.log_path)                             # the point is that both agree)
    own = r.loop_record
    assert log["fault_times_s"], "the plant's fault event is in the log"
    assert math.isfinite(own["fault_max_roll_err_deg"])        # the window saw the fault
    diff = {k: (own[k], log[k]) for k in ROW_KEYS if not _same(own[k], log[k])}
    assert diff == {}
    for k in ("in_control", "failed", "loss_of_control", "end_reason", "cut_short"):
        assert own[k] == log[k], k
    assert r.metrics["results_from"] == "log" and not r.metrics["log_stopped"]
    assert LOOP_RECORD_NOTE not in out


def test_a_log_that_stops_mid_flight_reports_the_loops_record_and_says_where(tmp_path):
    # ~45 kB a vehicle second at 250 Hz: 0.15 MB stops the log a few seconds into an ~8 s
    # flight; chunks of 0.05 wall s keep each write small whatever the lockstep speed
    r, out, err = _fly(tmp_path, **{"log.max_mb": 0.15, "log.flush_interval_s": 0.05})
    assert r.log_path.stat().st_size <= 150_000
    m = r.metrics
    assert m["results_from"] == "loop"
    stopped = m["log_stopped_t_s"]
    assert 0.0 < stopped < r.vehicle_s - 1.0                    # it stopped well before the end
    assert f"log stopped at t={stopped:.3f} s: {LOOP_RECORD_NOTE}" in out
    assert "flight log stopped at t" in err                     # the warning when it happened
    # what the loop measured: the whole flight, not the part the log holds
    held = [t for t, _ in open_log(r.log_path).messages("/vehicle/state")]
    assert held and max(held) == pytest.approx(stopped, abs=1e-6)   # where the file's ticks end
    partial = flight_metrics(r.log_path)
    assert m["duration_s"] == pytest.approx(r.vehicle_s, abs=0.05)
    # vehicle time (the samples' stamps), not the wall clock: the loop's record runs on past
    # the last sample the file holds
    assert m["t_last_s"] > partial["t_last_s"] + 1.0
    assert m["touchdown_speed_mps"] > 0.0 and m["max_pos_err_m"] > 0.0
    assert m == {**m, **r.loop_record}                          # every row number is the loop's
    assert m["in_control"] and r.exit_code == EXIT_OK, out + err
    assert out.count("yes") == 1                                # in control, from the loop's record


def test_a_log_that_cannot_take_a_tick_from_the_start_still_reports_the_flight(tmp_path):
    # the full disk of the issue (64 KiB free at start): nothing past the header reaches the file
    r, out, err = _fly(tmp_path, **{"log.max_mb": 0.001})
    m = r.metrics
    assert "no vehicle state in the log" not in out + err
    assert m["results_from"] == "loop" and m["log_stopped"] and m["log_stopped_t_s"] is None
    assert "log stopped before its first tick: results from the loop's own record" in out
    assert m["in_control"] and r.exit_code == EXIT_OK, out + err
    assert m["duration_s"] == pytest.approx(r.vehicle_s, abs=0.05)
