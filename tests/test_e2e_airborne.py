"""Never drop the aircraft, flown end to end (issue 20): real `companion` and `sitl_plant`
processes on real UDP (through tests/mav_relay.py where the test must see the vehicle), 250 Hz
lockstep, hover scenario. What counts is the plant's own record, its end report's line
`sitl-plant: airborne: highest disarm off the ground ..., N ticks armed in the air at zero
thrust` (sitl_plant/sim.py AirborneRecord, kept from the truth every tick): no disarm above
0.1 m and no zero-thrust setpoint obeyed in the air.

- a companion restarted in the air: the first is SIGKILLed hovering 5 m up, a second `companion
  fly` against the same plant finds the vehicle airborne and lands it (flight.on_start_in_air
  land) instead of taking that height as home and dropping it at the mission's end;
- SIGTERM in the air: AUTO.LAND to touchdown, then the disarm;
- a mission ending in the air (hover-step at 3 m/s: the reference has landed while the vehicle,
  held to 0.5 m/s down, is still high): the landing goes on down to touchdown before thrust goes to 0.
"""
import re
import signal
import subprocess
import sys

import numpy as np
import yaml
from netutil import Relay, free_port, stop_process

from companion.flightlog import open_log

OFFBOARD = 6
PLANT_RECORD = re.compile(r"^sitl-plant: airborne: highest disarm off the ground (none|[-\d.]+ m), "
                          r"(\d+) ticks armed in the air at zero thrust$", re.M)


def _config(tmp_path, position=None, **hover_step):
    path = tmp_path / "flight.yaml"
    body = {"flight": {"mission": "hover-step", "autonomous": "always", "hover_step": hover_step}}
    if position:
        body["position"] = position
    path.write_text(yaml.safe_dump(body))
    return str(path)


def _companion(tmp_path, config, port, log_dir):
    return subprocess.Popen([sys.executable, "-m", "companion", "fly", "--connect", f"udpin:127.0.0.1:{port}",
                             "--lockstep", "--controller", "adrc", "--rate-hz", "250", "--scenario", "hover",
                             "--config", config, "--log-dir", str(log_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _plant(port, extra=()):
    return subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--lockstep",
                             "--rate-hz", "250", "--lockstep-timeout", "0.2",
                             "--connect", f"udpout:127.0.0.1:{port}", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _plant_record(plant_out):
    """(highest disarm off the ground m or None, ticks at zero thrust in the air, fastest touchdown m/s)."""
    m = PLANT_RECORD.search(plant_out)
    assert m, plant_out
    disarm = None if m.group(1) == "none" else float(m.group(1)[:-2])
    touch = re.search(r"^sitl-plant: ground: .*fastest ([\d.]+) m/s", plant_out, re.M)
    assert touch, plant_out
    return disarm, int(m.group(2)), float(touch.group(1))


def _assert_never_dropped(plant_out):
    disarm, zero_ticks, touchdown_mps = _plant_record(plant_out)
    assert disarm is None or disarm <= 0.1, plant_out
    assert zero_ticks == 0, plant_out
    return touchdown_mps


def _events(out):
    path = re.search(r"^flight log: (.+\.mcap)$", out, re.M).group(1)
    return [m["message"] for _, m in open_log(path).messages("/events")]


def _fly_up(tmp_path, altitude_m, plant_args=()):
    """Plant, relay and a companion flying the hover-step mission with a long first hover."""
    relay_port, comp_port = free_port(), free_port()
    relay = Relay(relay_port, comp_port)
    config = _config(tmp_path, altitude_m=altitude_m, hold_s=60.0, speed_mps=1.5)
    plant = _plant(relay_port, plant_args)
    comp = _companion(tmp_path, config, comp_port, tmp_path / "first")
    return relay, plant, comp, config, comp_port


def _above(altitude_m):
    return lambda st: (st["armed"] and st["main_mode"] == OFFBOARD and st["z_m"] is not None
                       and st["z_m"] < -altitude_m)


def test_a_companion_restarted_in_the_air_lands_the_vehicle_instead_of_dropping_it(tmp_path):
    # between the two companions the plant free-runs and its offboard-loss failsafe descends; at
    # MPC_LAND_SPEED 0.3 m/s (PX4's default 0.7) it is still well up when a second companion,
    # slow to start on a loaded machine, takes over
    slow = tmp_path / "autopilot.yaml"
    slow.write_text("MPC_LAND_SPEED: 0.3\n")
    relay, plant, first, config, comp_port = _fly_up(tmp_path, 5.0, ("--autopilot-params", str(slow)))
    second = None
    try:
        st = relay.wait_for(_above(4.8), 120, "hovering 5 m up in OFFBOARD")
        first.kill()                       # a crash: no landing, no cleanup (systemd restarts it)
        first.communicate(timeout=10)
        second = _companion(tmp_path, config, comp_port, tmp_path / "second")
        out, err = second.communicate(timeout=180)
        st = relay.wait_for(lambda s: s["armed"] is False, 30, "the plant disarmed")
    finally:
        for p in (first, second):
            if p is not None:
                stop_process(p)
        stop_process(plant)
        plant_out = plant.communicate(timeout=20)[0]
        relay.close()
    touchdown_mps = _assert_never_dropped(plant_out)
    assert st["z_m"] > -0.1 and st["landed_state"] == 1, st
    events = _events(out)
    taken = [e for e in events if e.startswith("started with the vehicle in the air")]
    assert len(taken) == 1 and "no take-off" in taken[0] and "on_start_in_air: land" in taken[0], events
    z_taken = float(re.search(r"at \([-\d.]+, [-\d.]+, ([-\d.]+)\) m NED", taken[0]).group(1))
    assert z_taken < -1.0, taken            # it really was in the air when the second took over
    assert not any("lift-off" in e or e.startswith("mission starts") for e in events), events
    assert "disarmed" in events and second.returncode == 0, out + err
    assert re.search(r"^end: mission complete", out, re.M), out
    assert touchdown_mps <= 0.5, plant_out
    print(f"\nRESTART IN THE AIR: second companion took over at z = {z_taken:.2f} m, touchdown "
          f"{touchdown_mps:.2f} m/s; plant: {PLANT_RECORD.search(plant_out).group(0)}")


def test_sigterm_in_the_air_lands_to_touchdown_before_the_disarm(tmp_path):
    relay, plant, comp, _, _ = _fly_up(tmp_path, 3.0)
    try:
        relay.wait_for(_above(2.8), 120, "hovering 3 m up in OFFBOARD")
        comp.send_signal(signal.SIGTERM)   # systemctl stop
        out, err = comp.communicate(timeout=120)
        st = relay.wait_for(lambda s: s["armed"] is False, 30, "the plant disarmed")
    finally:
        stop_process(comp)
        stop_process(plant)
        plant_out = plant.communicate(timeout=20)[0]
        relay.close()
    _assert_never_dropped(plant_out)
    assert st["z_m"] > -0.1 and st["landed_state"] == 1, st
    events = _events(out)
    at = 0
    for needle in ("interrupted by the user: landing", "AUTO.LAND accepted", "disarmed"):
        at = next((i for i in range(at, len(events)) if needle in events[i]), None)
        assert at is not None, (needle, events)
    assert not any("no disarm in the air" in e for e in events), events
    print(f"\nSIGTERM IN THE AIR: plant: {PLANT_RECORD.search(plant_out).group(0)}")


def test_a_mission_ending_in_the_air_descends_to_touchdown_before_zero_thrust(tmp_path):
    # the reference lands at 3 m/s and crawls the last metre; the vehicle, held to 0.5 m/s down,
    # is still high when it has ended
    config = _config(tmp_path, altitude_m=8.0, hold_s=20.0, speed_mps=3.0, position={"vel_max_z_mps": 0.5})
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--scenario", "hover", "--controller", "adrc",
                        "--rate-hz", "250", "--config", config, "--log-dir", str(tmp_path)],
                       capture_output=True, text=True, timeout=180)
    # the reference runs more than 3 m ahead of the vehicle by design: the verdict is "NO
    # (position)"; what is tested is how the flight ends
    assert p.returncode in (0, 1) and "Traceback" not in p.stderr, p.stdout + p.stderr
    path = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M).group(1)
    log = open_log(path)
    plant_out = log.attachments["plant_output.txt"].decode()
    touchdown_mps = _assert_never_dropped(plant_out)
    events = [(t, m["message"]) for t, m in log.messages("/events")]
    end = [(t, e) for t, e in events if e.startswith("mission's end at mission time")]
    assert len(end) == 1 and "not down: descending at 0.4 m/s until touchdown" in end[0][1], events
    # the reference was home while the vehicle was still well above it: main sent thrust 0 here
    st = log.arrays("/vehicle/state", ["pos_ned.z"])
    z_end = st["pos_ned.z"][int(np.searchsorted(st["t"], end[0][0]))]
    assert z_end < -1.0, z_end
    assert [e for _, e in events].count("disarmed") == 1
    assert re.search(r"^end: mission complete", p.stdout, re.M), p.stdout
    print(f"\nMISSION ENDING IN THE AIR: the mission's end at z = {z_end:.2f} m, touchdown "
          f"{touchdown_mps:.2f} m/s; plant: {PLANT_RECORD.search(plant_out).group(0)}")
