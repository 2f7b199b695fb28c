"""End to end: take-off from where the vehicle really stands, with no ground windup.

`companion sitl` (which starts the plant as a separate process, real UDP on 127.0.0.1) flies the
first seconds of the paper mission from start offsets up to 1 m and with a 1 deg attitude-sensor
bias, empty and with 8 kg of liquid. Before the ground hold (docs/control.md, "Take-off") the
law wound up to full-scale torque on the legs and most of these never left the ground within
12 s (bench/takeoff.py). Each must lift off within 1 s of the same payload's nominal take-off
(started on the first waypoint, ideal sensors) with under 2 deg of true tilt.
"""
import concurrent.futures as cf
import math
import re
import subprocess
import sys

import pytest
import yaml

from companion.analysis.takeoff import takeoff_metrics
from companion.flightlog import open_log

RATE_HZ = 250
DURATION_S = 5.5          # the 8 kg nominal lift-off is near 3.8 s of mission time
TORQUE_MAX_NM = 125.6     # companion/default.yaml vehicle.torque_max_nm roll/pitch
# (offset north, offset east) m, attitude bias deg, liquid kg
CASES = (((0.0, 0.0), 0.0, 0.0), ((0.0, 0.0), 0.0, 8.0),
         ((1.0, 0.0), 1.0, 0.0), ((0.7, -0.7), 1.0, 8.0), ((0.0, 1.0), 0.0, 8.0),
         ((0.0, 0.0), 1.0, 8.0))


def _fly(case, root):
    (n, e), bias_deg, liquid = case
    name = f"takeoff_{n:g}_{e:g}_{bias_deg:g}_{liquid:g}"
    d = root / name
    d.mkdir()
    sc = d / "scenario.yaml"
    sc.write_text(yaml.safe_dump({
        "name": name, "duration_s": 60, "initial": {"pos_ned": [n, e, 0.0]},
        "payload": {"liquid_kg": liquid},
        "sensors": {"bias": {"attitude_rad": math.radians(bias_deg)}}}))
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--scenario", str(sc),
                        "--rate-hz", str(RATE_HZ), "--duration", str(DURATION_S),
                        "--log-dir", str(d / "logs")], capture_output=True, text=True, timeout=180)
    m = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M)
    assert m, p.stdout + p.stderr
    log = open_log(m.group(1))
    return p, log, takeoff_metrics(log, attitude_bias_rad=math.radians(bias_deg))


@pytest.fixture(scope="module")
def takeoffs(tmp_path_factory):
    root = tmp_path_factory.mktemp("takeoff")
    with cf.ThreadPoolExecutor(2) as pool:
        return dict(zip(CASES, pool.map(lambda c: _fly(c, root), CASES)))


@pytest.mark.parametrize("case", CASES[2:], ids=lambda c: f"{c[0]}m-{c[1]}deg-{c[2]}kg")
def test_lifts_off_on_time_and_level(takeoffs, case):
    p, log, m = takeoffs[case]
    assert p.returncode == 0, p.stdout + p.stderr
    nominal = takeoffs[((0.0, 0.0), 0.0, case[2])][2]["liftoff_s"]
    assert math.isfinite(m["liftoff_s"]), m
    assert abs(m["liftoff_s"] - nominal) < 1.0, (m, nominal)
    assert m["liftoff_tilt_deg"] < 2.0 and m["liftoff_max_tilt_deg"] < 2.0, m
    # on the legs only a bounded PD torque on the measured attitude error (a 1 deg bias: 5.7 N m)
    assert m["ground_torque_nm"] < 0.1 * TORQUE_MAX_NM, m


@pytest.mark.parametrize("case", CASES[:2], ids=["empty", "8kg"])
def test_nominal_takeoff_commands_no_torque_on_the_ground(takeoffs, case):
    p, log, m = takeoffs[case]
    assert p.returncode == 0, p.stdout + p.stderr
    assert 0.5 < m["liftoff_s"] < 5.0 and m["ground_torque_nm"] < 1e-6, m


def test_the_log_says_where_the_mission_started_and_when_it_lifted_off(takeoffs):
    _, log, m = takeoffs[((0.7, -0.7), 1.0, 8.0)]
    texts = [e.get("message", "") for _, e in log.messages("/events")]
    assert any(t.startswith("mission starts from (0.70, -0.70, 0.00) m NED") for t in texts), texts
    lift = [t for t in texts if t.startswith("lift-off at mission time")]
    assert len(lift) == 1, texts
    # the kinematic tests (5 cm or 0.2 m/s, held LIFTOFF_CONFIRM_S) declare it at most the
    # confirmation time after the true 5 cm mark (ideal sensors here), plus a tick (4 ms at 250 Hz)
    # and the event's rounding to 2 decimals (5 ms)
    from companion.control.ground import LIFTOFF_CONFIRM_S
    assert float(lift[0].split()[4]) <= m["liftoff_s"] + LIFTOFF_CONFIRM_S + 0.004 + 0.005
