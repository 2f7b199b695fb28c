"""`sitl-plant` command line (sitl_plant/cli.py): its argument parsing, its usage errors and the
wiring of `run` up to the simulation loop, in-process. Nothing flies: the loop, the endpoint and
the MAVLink link are replaced by recorders, so each test checks what the CLI handed them and
what it printed."""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import signal
import time
from types import SimpleNamespace

import pytest
from cli_table import run_main

import sitl_plant.autopilot.endpoint as endpoint_mod
import sitl_plant.cli as cli
import sitl_plant.sim as sim_mod
from sitl_plant.autopilot import mav
from sitl_plant.sim import AirborneRecord

KEY_HEX = "00112233445566778899aabbccddeeff" * 2


def run(argv):
    """main(argv) -> (exit code, stdout, stderr)."""
    return run_main(cli.main, argv)


# ------------------------------------------------------------------------- argument types
@pytest.mark.parametrize("text, want", [("2", 2.0), ("0.5", 0.5), ("1e3", 1000.0)])
def test_positive_accepts(text, want):
    assert cli._positive(text) == want


@pytest.mark.parametrize("text, problem", [("x", "not a number: 'x'"), ("0", "must be a positive number, got '0'"),
                                           ("-1", "must be a positive number, got '-1'"),
                                           ("nan", "must be a positive number, got 'nan'"),
                                           ("inf", "must be a positive number, got 'inf'")])
def test_positive_rejects_naming_the_text(text, problem):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        cli._positive(text)
    assert str(e.value) == problem


@pytest.mark.parametrize("text, want", [("0", 0.0), ("2.5", 2.5)])
def test_non_negative_accepts_zero(text, want):
    assert cli._non_negative(text) == want


@pytest.mark.parametrize("text, problem", [("two", "not a number: 'two'"), ("-0.1", "must be >= 0, got '-0.1'"),
                                           ("nan", "must be >= 0, got 'nan'"), ("inf", "must be >= 0, got 'inf'")])
def test_non_negative_rejects_naming_the_text(text, problem):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        cli._non_negative(text)
    assert str(e.value) == problem


@pytest.mark.parametrize("text, want", [("1000", 1000.0), ("250", 250.0), ("500", 500.0), ("1", 1.0),
                                        ("333.333333", 1000.0 / 3)])
def test_tick_rate_is_1000_over_a_whole_n_returned_exact(text, want):
    assert cli._tick_rate(text) == want       # exact: 1000 / round(n)


@pytest.mark.parametrize("text, alt", [
    ("400", "use 500 or 333.333 Hz"),       # a 2.5 ms tick: between 2 and 3 ms
    ("2000", "use 1000 Hz"),                # faster than 1 kHz: the 1 ms tick
    ("1500", "use 1000 Hz"),
    ("300", "use 333.333 or 250 Hz"),
])
def test_tick_rate_that_is_not_whole_ms_names_the_nearest_rates(text, alt):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        cli._tick_rate(text)
    msg = str(e.value)
    assert msg.startswith("must be 1000/N Hz for a whole N (ticks are stamped in whole ms); ")
    assert msg.endswith(alt), msg
    assert f"{float(text):g} Hz is a {1000.0 / float(text):g} ms tick" in msg


def test_noise_parses_channels_and_names_a_bad_item():
    assert cli._noise("attitude_rad=0.0035, gyro_rad_s=0.5,") == {"attitude_rad": 0.0035, "gyro_rad_s": 0.5}
    assert cli._noise(" pos_m = 2 ") == {"pos_m": 2.0}
    assert cli._noise("") == {}
    for bad in ("gyro_rad_s", "gyro_rad_s=x", "a=1,b"):
        with pytest.raises(argparse.ArgumentTypeError) as e:
            cli._noise(bad)
        item = bad.split(",")[-1]
        assert str(e.value) == f"expected CHANNEL=SIGMA, got {item!r}"


def test_signing_key_is_the_32_bytes_and_a_bad_one_is_named_without_the_key(tmp_path):
    assert cli._signing_key(KEY_HEX) == bytes.fromhex(KEY_HEX)
    f = tmp_path / "k"
    f.write_text(KEY_HEX + "\n")
    assert cli._signing_key(f"@{f}") == bytes.fromhex(KEY_HEX)
    with pytest.raises(argparse.ArgumentTypeError, match="64 hex digits"):
        cli._signing_key("abc")


# ------------------------------------------------------------------------------- the parser
def test_run_defaults():
    a = cli.build_parser().parse_args(["run"])
    assert (a.command, a.scenario, a.lockstep, a.rate_hz, a.connect) == \
        ("run", "hover", True, 1000.0, "udpout:127.0.0.1:14540")
    assert (a.duration, a.seed, a.start_spread_m, a.start_spread_yaw_deg) == (0.0, 0, 0.0, 0.0)
    assert (a.sensor_noise, a.lockstep_timeout, a.autopilot_params, a.speed_report) == (None, 2.0, None, False)
    assert (a.parent_pid, a.signing_key, a.verbose) == (None, None, False)


def test_run_options():
    a = cli.build_parser().parse_args([
        "run", "--scenario", "scenario3", "--realtime", "--rate-hz", "250", "--connect", "udpin:0.0.0.0:1",
        "--duration", "3", "--seed", "7", "--start-spread-m", "1.5", "--start-spread-yaw-deg", "20",
        "--sensor-noise", "gyro_rad_s=0.5", "--lockstep-timeout", "0.5", "--autopilot-params", "ap.yaml",
        "--speed-report", "--parent-pid", "42", "--signing-key", KEY_HEX, "--verbose"])
    assert (a.scenario, a.lockstep, a.rate_hz, a.connect, a.duration, a.seed) == \
        ("scenario3", False, 250.0, "udpin:0.0.0.0:1", 3.0, 7)
    assert (a.start_spread_m, a.start_spread_yaw_deg, a.sensor_noise) == (1.5, 20.0, {"gyro_rad_s": 0.5})
    assert (a.lockstep_timeout, a.autopilot_params, a.speed_report, a.parent_pid) == (0.5, "ap.yaml", True, 42)
    assert a.signing_key == bytes.fromhex(KEY_HEX) and a.verbose
    assert cli.build_parser().parse_args(["run", "--lockstep"]).lockstep is True


def test_params_defaults_and_repeatable_scenario():
    a = cli.build_parser().parse_args(["params"])
    assert (a.command, a.scenario, a.verbose) == ("params", [], False)
    a = cli.build_parser().parse_args(["params", "--scenario", "hover", "--scenario", "scenario3", "--verbose"])
    assert a.scenario == ["hover", "scenario3"] and a.verbose


@pytest.mark.parametrize("argv, text", [
    ([], "the following arguments are required: command"),
    (["fly"], "invalid choice: 'fly'"),
    (["run", "--lockstep", "--realtime"], "not allowed with argument"),
    (["run", "--rate-hz", "400"], "argument --rate-hz: must be 1000/N Hz"),
    (["run", "--lockstep-timeout", "0"], "argument --lockstep-timeout: must be a positive number"),
    (["run", "--duration", "-1"], "argument --duration: must be >= 0"),
    (["run", "--seed", "x"], "argument --seed: invalid int value"),
    (["run", "--parent-pid", "x"], "argument --parent-pid: invalid int value"),
    (["run", "--sensor-noise", "gyro"], "argument --sensor-noise: expected CHANNEL=SIGMA"),
    (["run", "--signing-key", "zz"], "argument --signing-key: "),
])
def test_usage_errors_exit_2_with_the_option_named(argv, text):
    code, out, err = run(argv)
    assert code == 2 and out == ""
    assert err.startswith("usage: sitl-plant") and f"sitl-plant{' run' if argv[:1] == ['run'] else ''}: error: " in err
    assert text in err, err


# ----------------------------------------------------------------------------- params, _fail
def test_params_prints_the_report_of_the_airframe_and_scenarios():
    code, out, err = run(["params", "--scenario", "hover"])
    assert code == 0 and err == ""
    assert out.startswith("Airframe (paper Table 1)\n") and "Hover (balanced, no faults)" in out
    code2, out2, _ = run(["params"])
    assert code2 == 0 and len(out2) < len(out)         # the scenario's margins are the difference


def test_params_bad_scenario_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: -1\n")
    code, out, err = run(["params", "--scenario", str(bad)])
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{bad}:1:") and "duration_s" in lines[0], err
    code, out, err = run(["params", "--scenario", "no_such_scenario"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no_such_scenario" in err


def test_fail_formats_with_and_without_a_place():
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli._fail("plain problem") == 2
        assert cli._fail(_Err("key: bad", "f.yaml:3:1", "full text"), verbose=True) == 2
        assert cli._fail(_Err("key: bad", None, "full text"), verbose=False) == 2
        assert cli._fail(_Err("key: worse", None, ""), verbose=True) == 2
    assert err.getvalue().splitlines() == [
        "sitl-plant: error: plain problem", "f.yaml:3:1: key: bad", "full text",
        "sitl-plant: error: key: bad", "sitl-plant: error: key: worse"]


class _Err(Exception):
    def __init__(self, text, where, details):
        super().__init__(text)
        self.where, self.details = where, details


# -------------------------------------------------------------------- run, up to the loop
class _Recorder:
    def __init__(self):
        self.calls = {}
        self.handlers = {}
        self.conn = None


@pytest.fixture
def wired(monkeypatch):
    """cmd_run with the link, the endpoint and the loop replaced by recorders."""
    rec = _Recorder()

    class Conn:
        closed = False

        def close(self):
            Conn.closed = True
            raise OSError("already closed")          # cmd_run ignores a failing close

    def open_link(connect, signing_key=None):
        rec.calls["open_link"] = (connect, signing_key)
        return Conn()

    class Endpoint:
        def __init__(self, conn, fc, inject_fault, tick_s, home_ned, esc, esc_streams):
            rec.calls["endpoint"] = dict(tick_s=tick_s, home_ned=home_ned, conn=conn, esc=esc,
                                         esc_streams=esc_streams)
            self.counters = {"rx": 3, "bad": 1}

    class Loop:
        def __init__(self, vehicle, fc, ep, rate_hz, lockstep, lockstep_timeout_s, spin_s, pilot,
                     start_timeout_s):
            rec.calls["loop"] = dict(rate_hz=rate_hz, lockstep=lockstep,
                                     lockstep_timeout_s=lockstep_timeout_s, spin_s=spin_s, pilot=pilot,
                                     start_timeout_s=start_timeout_s)
            self.spin = SimpleNamespace(summary=lambda: "SPIN")
            self.airborne = AirborneRecord()

        def request_stop(self, *a):
            rec.calls["stopped"] = True

        def run(self, duration, report=None):
            rec.calls["run"] = duration
            st = SimpleNamespace(sim_s=1.5, wall_s=0.5, speed=3.0, exchanges=7)
            if report is not None:
                report(st)
            return st

    handlers = {}
    monkeypatch.setattr(cli.mav, "open_link", open_link)
    monkeypatch.setattr(endpoint_mod, "MavlinkEndpoint", Endpoint)
    monkeypatch.setattr(sim_mod, "SimLoop", Loop)
    monkeypatch.setattr(signal, "signal", lambda s, h: handlers.__setitem__(s, h))
    rec.handlers = handlers
    rec.conn = Conn
    return rec


def test_run_wires_the_parsed_options_and_prints_how_it_ended(wired):
    code, out, err = run(["run", "--rate-hz", "250", "--duration", "2", "--lockstep-timeout", "0.5",
                          "--lockstep-spin-s", "0.002", "--lockstep-start-timeout", "7"])
    assert code == 0 and err == ""
    assert wired.calls["open_link"] == ("udpout:127.0.0.1:14540", None)
    assert wired.calls["endpoint"]["tick_s"] == 1.0 / 250.0
    assert wired.calls["endpoint"]["home_ned"] == (0.0, 0.0, 0.0)
    assert wired.calls["endpoint"]["esc_streams"] is False and callable(wired.calls["endpoint"]["esc"])
    loop = wired.calls["loop"]
    assert (loop["rate_hz"], loop["lockstep"], loop["lockstep_timeout_s"], loop["pilot"]) == (250.0, True, 0.5, None)
    assert (loop["spin_s"], loop["start_timeout_s"]) == (0.002, 7.0)
    assert wired.calls["run"] == 2.0
    assert set(wired.handlers) == {signal.SIGINT, signal.SIGTERM}
    assert wired.conn.closed
    assert out.splitlines() == [
        "sitl-plant: scenario hover, lockstep, 250 Hz, udpout:127.0.0.1:14540, for 2 simulated s",
        "sitl-plant: simulated 1.500 s in 0.500 s wall (speed 3.00 sim s/wall s, 7 lockstep exchanges)",
        "sitl-plant: lockstep waits: SPIN",
        "sitl-plant: ground: no touchdown",
        "sitl-plant: airborne: highest disarm off the ground none, 0 ticks armed in the air at zero thrust",
        "sitl-plant: counters rx=3 bad=1"]


def test_run_until_stopped_realtime_signed_with_speed_reports(wired):
    code, out, err = run(["run", "--realtime", "--signing-key", KEY_HEX, "--speed-report",
                          "--connect", "udpin:127.0.0.1:9"])
    assert code == 0 and err == ""
    assert wired.calls["open_link"] == ("udpin:127.0.0.1:9", bytes.fromhex(KEY_HEX))
    assert wired.calls["loop"]["lockstep"] is False and wired.calls["run"] is None
    assert out.splitlines()[:2] == [
        "sitl-plant: scenario hover, realtime, 1000 Hz, udpin:127.0.0.1:9, signed, until stopped",
        "sitl-plant: t = 1.5 s, speed 3.00 sim s/wall s"]


def test_signing_state_needs_a_signing_key(wired, tmp_path):
    code, out, err = run(["run", "--signing-state", str(tmp_path / "s.json")])
    assert code == 2 and err == "sitl-plant: error: --signing-state needs --signing-key\n"
    assert wired.conn.closed and "loop" not in wired.calls


def test_a_bad_signing_state_file_is_refused_in_one_line_naming_it(tmp_path, monkeypatch):
    import os
    os.environ.setdefault("MAVLINK20", "1")
    from companion.mav import mavlink
    from mavwire import signing

    class Conn:
        def __init__(self):
            self.signing_guard = signing.enable(mavlink.MAVLink(None, 1, 1), bytes.fromhex(KEY_HEX))

        def close(self):
            pass

    monkeypatch.setattr(cli.mav, "open_link", lambda connect, signing_key=None: Conn())
    bad = tmp_path / "s.json"
    bad.write_text("[1, 2]")
    code, out, err = run(["run", "--signing-key", KEY_HEX, "--signing-state", str(bad)])
    assert code == 2 and out == ""
    assert err == (f"sitl-plant: error: signing state {bad}: not a mavlink-signing-state file "
                   f"(delete it to start afresh: replays of the last minute are then accepted)\n")
    assert KEY_HEX not in err


def test_run_with_a_start_spread_prints_the_drawn_start(wired):
    code, out, _ = run(["run", "--start-spread-m", "2", "--seed", "3", "--duration", "1"])
    assert code == 0
    first = out.splitlines()[0]
    head = "sitl-plant: scenario hover, lockstep, 1000 Hz, udpout:127.0.0.1:14540, start ("
    assert first.startswith(head) and first.endswith(" deg (seed 3), for 1 simulated s"), first
    x, y = (float(v) for v in first[len(head):].split(")")[0].split(", "))
    assert 0.0 < math.hypot(x, y) <= 2.0                          # within the disc of 2 m
    assert (x, y) == pytest.approx(wired.calls["endpoint"]["home_ned"][:2], abs=5e-4)
    code, out, _ = run(["run", "--start-spread-yaw-deg", "10", "--seed", "3", "--duration", "1"])
    assert "start (0.000, 0.000) m yaw " in out.splitlines()[0]


def test_run_sensor_noise_reaches_the_vehicle_and_a_bad_channel_is_a_usage_error(wired, monkeypatch):
    import sitl_plant.vehicle as vehicle_mod
    seen = {}
    real = vehicle_mod.Vehicle

    def vehicle(af, sc, seed):
        seen["noise"], seen["seed"] = dict(sc.sensors.noise), seed
        return real(af, sc, seed=seed)
    monkeypatch.setattr(vehicle_mod, "Vehicle", vehicle)
    code, _, err = run(["run", "--sensor-noise", "gyro_rad_s=0.25", "--seed", "5", "--duration", "1"])
    assert code == 0 and err == "" and seen["noise"]["gyro_rad_s"] == 0.25 and seen["seed"] == 5
    wired.calls.clear()
    code, out, err = run(["run", "--sensor-noise", "sonar=1"])
    assert code == 2 and out == "" and "open_link" not in wired.calls
    assert len(err.strip().splitlines()) == 1 and "sonar" in err


def test_run_bad_inputs_are_one_line_and_nothing_opens(wired, tmp_path):
    ap = tmp_path / "ap.yaml"
    ap.write_text("MC_ROLL_P: -3\n")
    for argv, text in ((["run", "--scenario", "nope"], "nope"),
                       (["run", "--autopilot-params", str(ap)], "MC_ROLL_P"),
                       (["run", "--autopilot-params", str(tmp_path / "missing.yaml")], "missing.yaml")):
        code, out, err = run(argv)
        assert code == 2 and out == "", err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and text in lines[0], err
    assert "open_link" not in wired.calls


def test_run_a_bad_connection_is_one_line_naming_it(monkeypatch):
    def open_link(connect, signing_key=None):
        raise ValueError("unknown scheme")
    monkeypatch.setattr(cli.mav, "open_link", open_link)
    code, out, err = run(["run", "--connect", "bogus:1"])
    assert (code, out) == (2, "")
    assert err == "sitl-plant: error: --connect 'bogus:1': unknown scheme\n"


@pytest.mark.parametrize("text", ["bogus://x", "udpin:127.0.0.1", "udpout:127.0.0.1:port", "udpin::14540",
                                  "udpin:127.0.0.1:70000", "", "tcp:"])
def test_run_a_malformed_connection_string_names_the_forms_expected(text):
    code, out, err = run(["run", "--connect", text])
    assert (code, out) == (2, "")
    assert err == (f"sitl-plant: error: --connect {text!r}: expected one of udpin:HOST:PORT, "
                   f"udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or /dev/DEVICE[,BAUD]\n")


@pytest.mark.parametrize("text", ["udpin:0.0.0.0:14540", "udpout:127.0.0.1:14540", "tcp:localhost:5760",
                                  "tcpin:0.0.0.0:5760", "udp:127.0.0.1:14550", "/dev/ttyUSB0,57600"])
def test_the_connection_forms_expected_pass_the_check(text):
    mav.check_connection(text)


def test_parent_watch_stops_once_the_parent_is_gone(monkeypatch, capsys):
    monkeypatch.setattr(cli, "PARENT_POLL_S", 0.001)
    stopped = []
    cli._watch_parent(os.getppid() + 1000000, lambda: stopped.append(1))  # not our parent: gone
    for _ in range(2000):
        if stopped:
            break
        time.sleep(0.005)
    assert stopped == [1]
    assert f"sitl-plant: parent process {os.getppid() + 1000000} is gone; stopping" in capsys.readouterr().out


# ------------------------------------------------------------ the interface, option by option
def test_every_option_is_the_reviewed_one():
    """Flags, defaults, types, choices, metavars and help texts of every option (what --help
    shows), against the reviewed table tests/data/sitl-plant_options.json (an intended change:
    `python tests/cli_table.py`, then review its diff)."""
    from cli_table import expected, option_table
    got, want = option_table(cli.build_parser()), expected("sitl-plant")
    assert [r.get("flags", r.get("prog")) for r in got] == [r.get("flags", r.get("prog")) for r in want]
    for g, w in zip(got, want):
        assert g == w


def test_a_default_a_help_text_names_is_the_default():
    import re
    for a in cli.build_parser()._subparsers._group_actions[0].choices["run"]._actions:
        m = re.search(r"\(default ([^:)]+)", a.help or "")
        if m and m.group(1) != "baud 921600":
            assert float(m.group(1)) == float(a.default) if m.group(1)[0].isdigit() else \
                m.group(1) == a.default, a.dest


def test_run_hands_the_scenarios_pilot_to_the_loop_and_watches_the_parent(wired, monkeypatch, tmp_path):
    sc = tmp_path / "piloted.yaml"
    sc.write_text("name: piloted\npilot:\n  - {t: 2.0, arm: true}\n  - {t: 1.0, mode: OFFBOARD}\n")
    watched = []
    monkeypatch.setattr(cli, "_watch_parent", lambda pid, stop: watched.append((pid, stop)))
    code, out, _ = run(["run", "--scenario", str(sc), "--parent-pid", "4242", "--duration", "1"])
    assert code == 0 and out.startswith("sitl-plant: scenario piloted, lockstep")
    pilot = wired.calls["loop"]["pilot"]
    assert [(a.t, a.kind) for a in pilot.due(5.0)] == [(1.0, "mode"), (2.0, "arm")]
    (pid, stop), = watched
    assert pid == 4242 and stop.__name__ == "request_stop"
    stop()
    assert wired.calls["stopped"] is True


class _Ops(io.StringIO):
    """stdout that records writes and flushes, in order."""
    def __init__(self):
        super().__init__()
        self.ops = []

    def write(self, s):
        self.ops.append(("write", s))
        return super().write(s)

    def flush(self):
        self.ops.append(("flush",))


def test_run_flushes_its_banner_and_its_counters_for_a_parent_reading_a_pipe(wired):
    out = _Ops()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(["run", "--duration", "1"]) == 0
    writes = [i for i, op in enumerate(out.ops) if op[0] == "write" and op[1] != "\n"]
    banner, counters = writes[0], writes[-1]
    assert out.ops[banner][1].startswith("sitl-plant: scenario") and out.ops[counters][1].startswith("sitl-plant: counters")
    assert out.ops[banner + 2] == ("flush",) and out.ops[counters + 2] == ("flush",) and out.ops[-1] == ("flush",)


def test_parent_watch_polls_while_the_parent_lives(monkeypatch, capsys):
    import threading
    monkeypatch.setattr(cli, "PARENT_POLL_S", 0.001)
    parent = [77, 77, 77, 1]                       # the parent for 3 polls, then re-parented to 1
    monkeypatch.setattr(os, "getppid", lambda: parent.pop(0) if len(parent) > 1 else 1)
    died = []
    monkeypatch.setattr(threading, "excepthook", lambda a: died.append(a.exc_type))
    stopped = threading.Event()
    cli._watch_parent(77, stopped.set)
    assert stopped.wait(5.0) and died == [] and parent == [1]
    assert "sitl-plant: parent process 77 is gone; stopping" in capsys.readouterr().out


def test_run_flies_the_scenario_airframe_overrides_and_names_a_bad_one(wired, monkeypatch, tmp_path):
    # a motor-lag sweep point: T_m and the torque limit from the scenario's airframe: section
    import sitl_plant.vehicle as vehicle_mod
    seen = {}
    real = vehicle_mod.Vehicle

    def vehicle(af, sc, seed):
        seen["af"] = af
        return real(af, sc, seed=seed)
    monkeypatch.setattr(vehicle_mod, "Vehicle", vehicle)
    sc = tmp_path / "lag.yaml"
    sc.write_text("name: lag\nairframe:\n  motor_time_constant_s: 0.12\n  motor_torque_limit_nm: 10.0\n")
    code, _, err = run(["run", "--scenario", str(sc), "--duration", "1"])
    assert code == 0 and err == ""
    assert (seen["af"].motor_time_constant_s, seen["af"].motor_torque_limit_nm) == (0.12, 10.0)
    sc.write_text("name: lag\nairframe:\n  motor_time_constant_s: 0\n")
    wired.calls.clear()
    code, out, err = run(["run", "--scenario", str(sc)])
    assert code == 2 and "open_link" not in wired.calls
    assert err.strip() == f"{sc}:3:3: airframe.motor_time_constant_s: 0.0 out of range: must be > 0.0"
