"""End to end: in lockstep a flight is a function of (config, scenario, seed, plant options). The
same short flight (sensor noise, a motor fault in the air, take-off, AUTO.LAND at --duration and
the disarm) flown twice by `companion sitl` (a separate companion process starting its own plant
process, real UDP), both MCAP logs read back through companion.flightlog: the /tick streams are
identical, less the wall-clock timing field (period and compute time of each step)."""
import subprocess
import sys

from companion.flightlog import open_log

SCENARIO = """name: repro
description: hover-step with noisy sensors and a gain fault on motor 1 in the air
duration_s: 20
initial: {pos_ned: [0.03, -0.02, 0], yaw_deg: 1.5}
sensors:
  seed: 11
  noise: {attitude_rad: 0.0035, gyro_rad_s: 0.0052, accel_m_s2: 0.05, pos_m: 0.02, vel_m_s: 0.02}
faults:
  - {t: 1.8, motors: [1], kind: gain, magnitude: 0.8}
"""
WALL_CLOCK_FIELDS = ("timing",)


def _fly(tmp_path, name):
    out = tmp_path / name
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--scenario",
                        str(tmp_path / "repro.yaml"), "--controller", "frbfnn-adrc", "--mission",
                        "hover-step", "--rate-hz", "250", "--duration", "1.6", "--log-dir", str(out)],
                       capture_output=True, text=True, timeout=300)
    (path,) = out.glob("*.mcap")
    return p, open_log(path)


def _ticks(log):
    return [(t, {k: v for k, v in m.items() if k not in WALL_CLOCK_FIELDS})
            for t, m in log.messages("/tick")]


def test_the_same_lockstep_flight_twice_gives_the_same_tick_stream(tmp_path):
    (tmp_path / "repro.yaml").write_text(SCENARIO)
    runs = [_fly(tmp_path, name) for name in ("a", "b")]
    events = []
    for p, log in runs:
        assert "Traceback" not in p.stderr, p.stderr
        ev = [(round(t, 3), m["message"]) for t, m in log.messages("/events")]
        text = "\n".join(e for _, e in ev)
        # the flight this test is about: noise, the fault in the air, the hand-overs, the disarm
        assert "SIM: motor 1 fault gain 0.8 at 1.80 s" in text and "lift-off" in text, text
        assert "AUTO.LAND accepted" in text and "flight end: duration reached" in text, text
        assert "lockstep: no setpoint" not in text, "the plant free-ran: not a lockstep flight"
        events.append([e for e in ev if not e[1].startswith(("health:", "state stale", "state samples",
                                                             "no state sample"))])
    a, b = (_ticks(log) for _, log in runs)
    assert len(a) > 500
    # the hand-overs at the same vehicle time in both flights (what varied before)
    marks = ("OFFBOARD accepted", "arm accepted", "mission starts", "AUTO.LAND accepted", "flight end")
    assert [e for e in events[0] if e[1].startswith(marks)] == \
           [e for e in events[1] if e[1].startswith(marks)]
    assert len(a) == len(b)
    first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert first is None, f"tick {first} differs: {a[first]} != {b[first]}"
    # the noise is there: the measured roll is not constant in the pre-flight stream
    rolls = {m["state"]["euler"]["roll"] for _, m in a[:50]}
    assert len(rolls) > 10


def test_collect_twice_with_the_same_seed_collects_the_same_data(tmp_path):
    from companion.config import parse_config
    from companion.experiment.collect import collect, manifest_logs
    # one short collection flight (its seeded fault, payload, noise and excitation), twice
    base = parse_config({"mission": {"waypoints_ned": [[0, 0, -1.0], [1.0, 0, -1.0]]}})
    streams = []
    for name in ("a", "b"):
        collect(tmp_path / name, seed=5, base_cfg=base, limit=1, progress=False)
        (log_path,) = manifest_logs(tmp_path / name / "manifest.json")
        streams.append(_ticks(open_log(log_path)))
    assert len(streams[0]) > 1000 and len(streams[0]) == len(streams[1])
    first = next((i for i, (x, y) in enumerate(zip(*streams)) if x != y), None)
    assert first is None, f"tick {first} differs"
