"""End to end: `companion sitl` (which starts `python -m sitl_plant run` itself) as a SEPARATE process,
real MAVLink 2 over UDP on 127.0.0.1, a ~15 s hover-and-step flight per controller, log read back.

The loop runs at 250 Hz here to keep the file short on 2 cores (1 kHz works too; bench/bench_loop.py
--sitl measures it). Nothing is faked: both programs are real processes on real sockets.
"""
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from companion.control.model_file import load_model
from companion.analysis import flight_metrics
from companion.flightlog import open_log

RATE_HZ = 250
CONTROLLERS = ("px4", "adrc", "nneso-adrc", "frbfnn-adrc")
TOPICS = ("/vehicle/state", "/setpoint", "/command", "/motors", "/timing", "/events")


def run_companion(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """One hover-step flight per controller (run once, checked by several tests)."""
    out = {}
    for c in CONTROLLERS:
        log_dir = tmp_path_factory.mktemp(c)
        p = run_companion("sitl", "--mission", "hover-step", "--scenario", "hover", "--controller", c,
                          "--rate-hz", str(RATE_HZ), "--log-dir", str(log_dir))
        m = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M)
        out[c] = (p, m.group(1) if m else None)
    return out


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_flight_exits_zero_and_prints_results(flights, controller):
    p, path = flights[controller]
    assert p.returncode == 0, p.stdout + p.stderr
    assert path is not None
    assert "in_control" in p.stdout and re.search(rf"^hover\s+{controller}\s.*\byes$", p.stdout, re.M)
    assert "network:" in p.stdout and "Traceback" not in p.stderr


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_no_plant_leftovers_after_a_good_flight(flights, controller):
    _, path = flights[controller]
    # the plant's output is in the log it belongs to, not in a file left beside it
    assert [p.name for p in Path(path).parent.iterdir()] == [Path(path).name]
    out = open_log(path).attachments["plant_output.txt"].decode()
    assert "sitl-plant: scenario hover, lockstep" in out and "sitl-plant: counters" in out


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_log_channels_rates_and_metadata(flights, controller, tmp_path):
    _, path = flights[controller]
    log = open_log(path)
    assert log.complete
    for topic in TOPICS:
        assert log.count(topic) > 0, topic
    assert (log.count("/control/axes") > 0) == (controller != "px4")
    # state and command at the loop rate (vehicle time), within 10 %
    for topic in ("/vehicle/state", "/command"):
        t = log.arrays(topic, [])["t"]
        rate = (len(t) - 1) / (t[-1] - t[0])
        assert abs(rate - RATE_HZ) < 0.1 * RATE_HZ, (topic, rate)
    run = log.metadata["run"]
    assert run["controller"] == controller and run["scenario"] == "hover"
    assert run["output_mode"] == ("attitude" if controller == "px4" else "torque")
    cfg = yaml.safe_load(log.metadata["config"]["yaml"])
    assert cfg["controller"]["name"] == controller and cfg["loop"]["rate_hz"] == RATE_HZ
    assert yaml.safe_load(log.attachments["config.yaml"]) == cfg
    events = [m["message"] for _, m in log.messages("/events")]
    for needle in ("OFFBOARD accepted", "arm accepted", "mission complete", "disarmed"):
        assert any(needle in e for e in events), (needle, events)
    # the networks as online adaptation left them, in model-file format, loadable as a model
    adapted = log.attachments.get("network_adapted.json")
    assert (adapted is not None) == (controller in ("nneso-adrc", "frbfnn-adrc"))
    if adapted is not None:
        p = tmp_path / "adapted.json"
        p.write_bytes(adapted)
        model = load_model(str(p))
        assert set(model.axes) == {"roll", "pitch", "yaw"}
        assert any(w != 0.0 for a in model.axes.values() for w in a.weights)   # it learned
        assert model.provenance["sample_count"] > 1000
        assert model.provenance["source_logs"] == [Path(path).name]


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_tracking_error_stays_bounded(flights, controller):
    _, path = flights[controller]
    log = open_log(path)
    m = flight_metrics(log)
    assert m["in_control"], m.get("failed")
    assert m["rms_roll_err_deg"] < 3.0 and m["rms_pitch_err_deg"] < 3.0
    # position error at hover: the last 1.5 s of each hold (reference at rest, in the air)
    sp = log.arrays("/setpoint", ["pos_ned_d.x", "pos_ned_d.y", "pos_ned_d.z", "vel_ned_d.x",
                                  "vel_ned_d.y", "vel_ned_d.z", "phase"])
    st = log.arrays("/vehicle/state", ["pos_ned.x", "pos_ned.y", "pos_ned.z"])
    at_rest = ((np.abs(sp["vel_ned_d.x"]) + np.abs(sp["vel_ned_d.y"]) + np.abs(sp["vel_ned_d.z"]) == 0)
               & np.isin(sp["phase"], ["takeoff", "path"]))
    hold_end = np.zeros_like(at_rest)
    holds = 0
    n = np.arange(len(at_rest))
    for s0 in np.flatnonzero(at_rest & ~np.r_[False, at_rest[:-1]]):
        s1 = s0
        while s1 + 1 < len(at_rest) and at_rest[s1 + 1]:
            s1 += 1
        if sp["t"][s1] - sp["t"][s0] < 2.0:   # a single at-rest sample (start of a move), not a hold
            continue
        holds += 1
        hold_end |= (sp["t"] >= sp["t"][s1] - 1.5) & (n >= s0) & (n <= s1)
    assert holds == 2 and hold_end.sum() > RATE_HZ  # after take-off and after the step
    idx = np.searchsorted(st["t"], sp["t"][hold_end]).clip(0, len(st["t"]) - 1)
    err = np.sqrt((st["pos_ned.x"][idx] - sp["pos_ned_d.x"][hold_end]) ** 2
                  + (st["pos_ned.y"][idx] - sp["pos_ned_d.y"][hold_end]) ** 2
                  + (st["pos_ned.z"][idx] - sp["pos_ned_d.z"][hold_end]) ** 2)
    assert err.max() < 0.5, err.max()
    # it really flew: reached ~2 m and came back down
    assert st["pos_ned.z"].min() < -1.8 and st["pos_ned.z"][-1] > -0.1


def test_log_reads_with_the_mcap_library_directly(flights):
    _, path = flights["frbfnn-adrc"]
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic for ch in summary.channels.values()}
        assert topics == {"/tick", "/vehicle/pose", "/tf", "/events"}   # one /tick per tick
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert counts["/tick"] > 14 * RATE_HZ
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["run"]["controller"] == "frbfnn-adrc" and "network" in meta["run"]
        assert "shipped trained model" in meta["run"]["network"] and "online-adapted" in meta["run"]["network"]
        last = None
        for _, channel, message in reader.iter_messages(topics=["/tick"]):
            assert last is None or message.log_time >= last
            last = message.log_time
        # the 15.4 s mission, then the descent on to a detected touchdown (1.5 s measured)
        assert last is not None and 15.4 <= last / 1e9 <= 15.4 + 3.0


def test_bad_scenario_exits_2_with_the_plants_message(tmp_path):
    p = run_companion("sitl", "--scenario", "no-such-scenario", "--mission", "hover-step",
                      "--log-dir", str(tmp_path), timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "no-such-scenario" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr        # one line says why
    assert list(tmp_path.iterdir()) == []                            # and nothing is left


def test_bad_scenario_file_is_located_in_one_line(tmp_path):
    sc = tmp_path / "mine.yaml"
    sc.write_text("name: mine\ninitial:\n  pos_ned: [0, 0, 0]\n  heading: 5\n")
    p = run_companion("sitl", "--scenario", str(sc), "--mission", "hover-step",
                      "--log-dir", str(tmp_path / "logs"), timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()]
    assert p.stderr.startswith(f"{sc}:4:3: initial.heading: unknown key"), p.stderr


def test_bad_config_exits_2_naming_the_key(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("attitude:\n  ladrc:\n    settle_time_s: [-1, 0.5, 2.0]\n")
    p = run_companion("sitl", "--config", str(cfg), timeout=30)
    assert p.returncode == 2
    assert "attitude.ladrc.settle_time_s[0]" in p.stderr and "Traceback" not in p.stderr
    assert p.stderr.startswith(f"{cfg}:3:21: attitude.ladrc.settle_time_s[0]: ")
    cfg.write_text("loop:\n  rate_hz: [1\n")                     # a YAML syntax error
    p = run_companion("sitl", "--config", str(cfg), timeout=30)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"{cfg}:3:1: not valid YAML: expected ',' or ']', but got '<stream end>'"]
    p = run_companion("sitl", "--config", str(cfg), "--verbose", timeout=30)
    assert "while parsing a flow sequence" in p.stderr                 # details on request
