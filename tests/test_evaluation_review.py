"""results_table and review() text output."""
import math

from companion.analysis import flight_metrics, results_table, review
from companion.flightlog import FlightLogWriter, open_log, run_metadata


def write(path, roll_err_deg=2.0, n=50, close=True):
    w = FlightLogWriter(path, run_metadata("scenario3", "frbfnn-adrc", "x: 1\n"),
                        {"config.yaml": b"x: 1\n"}, flush_interval_s=0.001)
    e = math.radians(roll_err_deg)
    for i in range(n):
        t = i * 0.01
        w.vehicle_state(t, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (-e, 0, 0))
        w.setpoint(t, 0.0, 0.0, 0.0, 260.0, (0, 0, -2), (0, 0, 0), "path")
        w.timing(t, 0.01, 0.002, 0)
    w.event(0.2, "WARNING", "motor 3 bias fault")
    w.event(0.3, "INFO", "mode OFFBOARD")
    # not faults: "default" contains "fault"; an INFO event is no fault report
    w.event(0.0, "INFO", "companion start: network untrained (default centres, zero weights)")
    w.event(0.4, "INFO", "faults scheduled: none")
    if close:
        w.close()
    return w


def test_results_table_fixed_width_rows(tmp_path):
    write(tmp_path / "a.mcap", 2.0)
    m = flight_metrics(open_log(tmp_path / "a.mcap"))
    bad = dict(m, controller="a-very-long-controller-name", rms_roll_err_deg=float("nan"),
               in_control=False, failed=["tilt 70.0 deg >= 60 deg at t=1.00 s"])
    text = results_table([m, bad])
    lines = text.splitlines()
    head, rule, good_row, bad_row = lines
    assert head.split() == ["scenario", "controller", "rms_roll_deg", "rms_pitch_deg",
                            "max_roll_deg", "max_pitch_deg", "pos_rms_m", "max_tilt_deg",
                            "in_control"]
    cols = good_row.split()
    assert cols[:2] == ["scenario3", "frbfnn-adrc"]
    assert cols[2] == "2.000" and cols[4] == "2.00" and cols[-1] == "yes"
    # columns line up: every numeric field ends where its header ends
    end = head.index("rms_roll_deg") + len("rms_roll_deg")
    assert good_row[:end].endswith("2.000") and bad_row[:end].endswith("-")
    assert bad_row.endswith("NO (tilt)") and " a-very-long-controller-name " in bad_row
    assert "~" not in text                                   # no name is cut
    assert len(good_row[: head.index("in_control")]) == len(bad_row[: head.index("in_control")])


def test_results_table_keeps_long_scenario_names(tmp_path):
    write(tmp_path / "a.mcap")
    m = flight_metrics(open_log(tmp_path / "a.mcap"))
    text = results_table([dict(m, scenario="scenario3_negative_bias"), m])
    assert text.splitlines()[2].split()[0] == "scenario3_negative_bias"
    assert text.splitlines()[3].split()[0] == "scenario3"


def test_review_of_a_complete_log(tmp_path):
    write(tmp_path / "a.mcap")
    text = review(tmp_path / "a.mcap")
    assert "a.mcap" in text and "  complete" in text
    assert "scenario: scenario3" in text and "controller: frbfnn-adrc" in text
    assert "config.yaml (5 B)" in text
    assert "stayed in control" in text
    assert "fault events: 1" in text
    assert "missed deadlines 0 (50 samples)" in text
    assert "    0.200 s  WARNING motor 3 bias fault" in text
    assert "    0.300 s  INFO    mode OFFBOARD" in text


def test_review_of_a_crashed_log_says_incomplete(tmp_path):
    p = tmp_path / "crash.mcap"
    w = write(p, close=False)
    import time
    cut = tmp_path / "cut.mcap"
    end = time.monotonic() + 30          # the writer process flushes within ~1 ms; a loaded
    while True:                          # machine may delay it: "crash" = copy the file once
        cut.write_bytes(p.read_bytes())  # it holds the flushed ticks (the last one is still open)
        if open_log(cut).count("/vehicle/state") >= 49 or time.monotonic() > end:
            break
        time.sleep(0.05)
    w.close()
    text = review(cut)
    assert "INCOMPLETE:" in text
    assert "stayed in control" in text


def test_a_cut_short_flight_says_why_in_the_table_never_yes():
    from companion.analysis import results_table
    row = {"scenario": "s", "controller": "c", "in_control": False,
           "failed": ["flight cut short: link lost"], "max_tilt_deg": 0.0}
    assert results_table([row]).splitlines()[-1].endswith("NO (link lost)")
    row["failed"].append("tilt 70.0 deg >= 60 deg at t=3.00 s")
    assert results_table([row]).splitlines()[-1].endswith("NO (link lost,tilt)")
