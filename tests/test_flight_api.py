"""The flight as a library (companion.flight): what the CLI, collect/evaluate and benchmarks call.

Real flights: the plant is a separate process on real UDP (127.0.0.1), the log a real MCAP file.
"""
import io

import pytest

from companion.config import load_config
from companion.flight import (EXIT_BAD_INPUT, EXIT_OK, FlightResult, FlightSetupError,
                              check_log_dir, fly_sitl)
from companion.flightlog import open_log


def _cfg(tmp_path, **extra):
    return load_config(None, {"loop.mode": "lockstep", "log.dir": str(tmp_path),
                              "flight.mission": "hover-step", "controller.name": "adrc",
                              "loop.rate_hz": 250.0, "flight.duration_s": 4.0, **extra})


def test_fly_sitl_returns_the_record_of_a_flight_and_keeps_its_report_in_the_given_streams(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    r = fly_sitl(_cfg(tmp_path), "hover", out=out, err=err)
    assert isinstance(r, FlightResult)
    assert r.exit_code == EXIT_OK and r.in_control, out.getvalue() + err.getvalue()
    assert r.end_reason == "duration reached"
    assert r.log_path is not None and r.log_path.parent == tmp_path and r.log_path.exists()
    assert r.metrics["in_control"] is True and r.metrics["controller"] == "adrc"
    # 4 s of mission at 250 Hz, plus take-off and landing: steps and vehicle time agree
    assert r.steps > 4.0 * 250 and r.vehicle_s > 4.0
    assert abs(r.steps / r.vehicle_s - 250.0) < 5.0
    assert f"flight log: {r.log_path}" in out.getvalue()        # the report went to `out`
    log = open_log(r.log_path)
    assert log.complete and log.metadata["run"]["controller"] == "adrc"
    d = r.to_dict()
    assert d["log_path"] == str(r.log_path) and d["exit_code"] == 0


def test_fly_sitl_a_bad_scenario_is_bad_input_and_flies_nothing(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    r = fly_sitl(_cfg(tmp_path), str(tmp_path / "no-such-scenario.yaml"), out=out, err=err)
    assert r.exit_code == EXIT_BAD_INPUT and not r.in_control
    assert r.end_reason == "not connected" and r.steps == 0
    assert not list(tmp_path.glob("*.mcap"))


def test_check_log_dir_refuses_a_directory_it_cannot_write(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(FlightSetupError, match="not writable"):
        check_log_dir(blocker / "logs")
    assert check_log_dir(tmp_path / "new") == tmp_path / "new"
