"""Link loss flown end to end: the plant and the companion talk through a UDP relay process the
test controls (tests/mav_relay.py); neither program is changed or mocked.

Scenario 3 (8 kg of liquid), hover-step mission, 250 Hz lockstep. The plant free-runs 0.2 s after
its setpoints stop (--lockstep-timeout), so a cut lasts in simulated time what it lasts on the wall.
PX4's rules (docs/…/px4-behaviour.md): after COM_OF_LOSS_T (1 s) without setpoints the failsafe
lands the vehicle; it does not return to OFFBOARD by itself when the link comes back.
"""
import json
import re
import subprocess
import sys
import time

from netutil import Relay, free_port, stop_process

from companion.flightlog import open_log

MAV_LANDED_STATE_ON_GROUND = 1
AUTO, LAND = 4, 6


def _start(tmp_path):
    relay_port, comp_port = free_port(), free_port()
    relay = Relay(relay_port, comp_port)
    comp = subprocess.Popen([sys.executable, "-m", "companion", "fly", "--connect", f"udpin:127.0.0.1:{comp_port}",
                             "--lockstep", "--mission", "hover-step", "--controller", "frbfnn-adrc",
                             "--rate-hz", "250", "--scenario", "scenario3", "--autonomous", "always", "--log-dir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "scenario3", "--lockstep",
                              "--rate-hz", "250", "--lockstep-timeout", "0.2",
                              "--connect", f"udpout:127.0.0.1:{relay_port}"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return relay, comp, plant


def _hovering(st):
    """In OFFBOARD above 1.5 m: taking off / in the first hover of the hover-step mission.

    Not during the 1 m step: in torque output the plant keeps applying the last torque setpoint
    until COM_OF_LOSS_T, as PX4 v1.13 did with actuator controls, and a cut while the law
    commands a step's torque tilted the vehicle 24.6-27.5 deg before the failsafe levelled it
    (measured; docs/companion.md "Link loss"). The companion cannot act during a cut."""
    return st["armed"] and st["main_mode"] == 6 and st["z_m"] is not None and st["z_m"] < -1.5


def test_a_1_5_s_cut_mid_flight_hands_the_vehicle_to_the_failsafe_and_the_companion_does_not_fight_it(tmp_path):
    relay, comp, plant = _start(tmp_path)
    try:
        relay.wait_for(_hovering, 60, "in OFFBOARD above 1.5 m")
        relay.cmd("drop")
        time.sleep(1.5)
        relay.cmd("pass")
        out, err = comp.communicate(timeout=120)
        st = relay.wait_for(lambda s: s["armed"] is False, 30, "the plant disarmed")
    finally:
        for p in (comp, plant):
            stop_process(p)
        relay.close()
    # the autopilot's failsafe took over and landed; it never went back to OFFBOARD
    assert (st["main_mode"], st["sub_mode"]) == (AUTO, LAND), st
    assert st["landed_state"] == MAV_LANDED_STATE_ON_GROUND and st["z_m"] > -0.1, st
    assert st["max_tilt_while_dropped_or_after_deg"] <= 15.0, json.dumps(st)
    # the companion asked for OFFBOARD once, before the cut, and never again
    assert st["offboard_requests_at_cut"] == 1 and st["offboard_requests"] == 1, st
    assert comp.returncode == 3, out + err                   # 3 = failsafe
    assert "failsafe" in err and "Traceback" not in err
    assert re.search(r"^end: failsafe: autopilot switched to AUTO\.LAND", out, re.M), out
    assert "NO (failsafe" in out and " yes" not in out
    path = re.search(r"^flight log: (.+\.mcap)$", out, re.M).group(1)
    events = [m["message"] for _, m in open_log(path).messages("/events")]
    assert any("holding level" in e for e in events), events
    assert any("not re-requesting OFFBOARD" in e for e in events), events
    assert any("landed and disarmed after the failsafe" in e for e in events), events
    assert events[-1].startswith("flight end: failsafe") or any(
        e.startswith("flight end: failsafe") for e in events)
    review = subprocess.run([sys.executable, "-m", "companion", "review", path], capture_output=True,
                            text=True, timeout=60)
    assert "flight ended: failsafe" in review.stdout and "(cut short)" in review.stdout
    print(f"\nLINK CUT 1.5 s: plant max tilt after the cut {st['max_tilt_while_dropped_or_after_deg']:.2f} deg "
          f"(whole flight {st['max_tilt_deg']:.1f}), companion exit {comp.returncode}, "
          f"{re.search(r'^end: .*$', out, re.M).group(0)}")


def test_a_cut_for_good_lands_and_disarms_the_plant_and_the_companion_says_link_lost(tmp_path):
    relay, comp, plant = _start(tmp_path)
    try:
        relay.wait_for(_hovering, 60, "in OFFBOARD above 1.5 m")
        relay.cmd("drop")
        t_cut = time.monotonic()
        out, err = comp.communicate(timeout=60)
        waited = time.monotonic() - t_cut
        st = relay.wait_for(lambda s: s["armed"] is False, 30, "the plant disarmed")
    finally:
        for p in (comp, plant):
            stop_process(p)
        relay.close()
    assert st["landed_state"] == MAV_LANDED_STATE_ON_GROUND and st["z_m"] > -0.1, st
    assert st["max_tilt_while_dropped_or_after_deg"] <= 15.0, json.dumps(st)
    assert comp.returncode == 1, out + err
    assert 3.0 <= waited < 20.0                               # link.link_loss_s = 3 s, then it exits
    assert "companion: link lost: nothing from the autopilot for 3.0 s" in err and "Traceback" not in err
    assert "NO (link lost)" in out, out
    print(f"\nLINK CUT for good: plant max tilt after the cut {st['max_tilt_while_dropped_or_after_deg']:.1f} deg, "
          f"companion exit {comp.returncode} after {waited:.1f} s")
