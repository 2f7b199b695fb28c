"""End to end, rates mode and the pilot hand-over: `fly_sitl` starts the plant as a separate
process, real MAVLink 2 on UDP 127.0.0.1, lockstep 250 Hz, the MCAP log read back.

1. `output.mode: rates` (PX4 >= 1.14): scenario 3's load and both of its faults inside a hover-step;
   the plant's built-in rate loop flies our body-rate commands; the rate-lag observer estimates the
   fault (z3 changes sign with the second fault) and the flight stays in control.
2. Hand-over (`flight.autonomous: never`): the scenario plays the pilot on the RC (sitl_plant/
   pilot.py): arm, OFFBOARD on the ground (the companion flies the mission), AUTO.LOITER in the air
   (the companion yields), OFFBOARD again in the air, AUTO.LAND. The companion sends no mode or
   arming command. At the in-air switch, with a motor fault being held by the autopilot's rate
   integrator, attitude, thrust and torque do not step (measured: roll within 1.3 deg, thrust within
   1.6 %, roll torque within 0.05 of full scale; without the bumpless start: thrust 364 -> 252 N,
   roll torque 0.26 -> -0.10, roll 3.0 deg, 0.6 m lost).
"""
import io

import numpy as np
import pytest
import yaml

from companion.config import load_config
from companion.flight import EXIT_OK, fly_sitl
from companion.flightlog import open_log

FAULTS = [{"t": 5.0, "motors": [2, 3], "kind": "gain", "magnitude": 0.8},
          {"t": 9.0, "motors": [2, 3], "kind": "bias", "magnitude": 0.10}]


def _cfg(tmp_path, **extra):
    return load_config(None, {"loop.mode": "lockstep", "log.dir": str(tmp_path / "logs"),
                              "flight.mission": "hover-step", "loop.rate_hz": 250.0, **extra})


def _scenario(tmp_path, **body):
    p = tmp_path / f"{body['name']}.yaml"
    p.write_text(yaml.safe_dump(body))
    return str(p)


def _fly(cfg, scenario, err=None):
    out, err = io.StringIO(), err if err is not None else io.StringIO()
    r = fly_sitl(cfg, scenario, out=out, err=err)
    assert r.exit_code == EXIT_OK, out.getvalue() + err.getvalue()
    return r, open_log(r.log_path)


def test_rates_mode_flies_scenario3_load_and_faults_and_estimates_the_fault(tmp_path):
    # 4 kg, not scenario 3's full 8 kg: with 8 kg from take-off the pair's 0.8 gain at 5 s leaves
    # too little thrust (motors 2 and 3 at full output) and the vehicle sinks to the ground in
    # torque mode as in rates mode (in the paper's mission the tank is lighter by the faults)
    sc = _scenario(tmp_path, name="scenario3_hover_step", duration_s=60,
                   payload={"liquid_kg": 4.0, "spray_rate_kg_s": 0.04}, faults=FAULTS)
    r, log = _fly(_cfg(tmp_path, **{"output.mode": "rates", "controller.name": "frbfnn-adrc"}), sc)
    assert r.end_reason == "mission complete" and r.metrics["in_control"] is True
    assert r.metrics["loss_of_control"] == [] and r.metrics["pos_rms_err_m"] < 0.6
    assert log.metadata["run"]["output_mode"] == "rates"
    assert set(log.arrays("/command", ["mode"])["mode"]) == {"rates"}
    # the body-rate commands stay inside the configured limits (roll, pitch 1.5 rad/s)
    c = log.arrays("/command", ["normalized.roll", "normalized.pitch"])
    assert np.abs(c["normalized.roll"]).max() <= 1.5 and np.abs(c["normalized.roll"]).max() > 0.01
    ax = log.arrays("/control/axes", ["roll.z3", "roll.nn"])

    def mean(a, b):
        w = (ax["t"] > a) & (ax["t"] < b)
        return float(ax["roll.z3"][w].mean())
    # gain fault on the left motors: negative roll disturbance; the bias fault reverses it.
    # Without the rate-lag term in the observer, z3 would carry -p/tau instead (unit tests).
    assert mean(6.0, 9.0) < -1.0 and mean(10.0, 13.0) > 1.0, (mean(6.0, 9.0), mean(10.0, 13.0))
    assert np.abs(ax["roll.nn"]).max() > 0.0          # the network adapts in rates mode too


@pytest.mark.parametrize("output", ["torque", "rates"])
def test_handover_with_the_pilot_is_bumpless_and_yields_at_once(tmp_path, output):
    sc = _scenario(tmp_path, name="handover", duration_s=60, payload={"liquid_kg": 4.0},
                   # the fault is held by the autopilot's rate integrator at the in-air switch;
                   # cleared before the pilot's AUTO.LAND (the plant's lander is no fault-tolerant one)
                   faults=[FAULTS[0], {"t": 12.5, "motors": [2, 3], "kind": "clear"}],
                   pilot=[{"t": 2.0, "arm": True}, {"t": 2.05, "mode": "OFFBOARD"},
                          {"t": 8.0, "mode": "AUTO.LOITER"}, {"t": 11.0, "mode": "OFFBOARD"},
                          {"t": 13.0, "mode": "AUTO.LAND"}])
    cfg = _cfg(tmp_path, **{"output.mode": output, "controller.name": "adrc",
                            "flight.autonomous": "never"})
    err = io.StringIO()
    r, log = _fly(cfg, sc, err)
    assert r.end_reason == "disarmed after the pilot's flight"
    assert err.getvalue().count("companion: waiting for the pilot to arm and select OFFBOARD") == 1
    assert log.metadata["run"]["autonomous"] == "no (the pilot arms and selects OFFBOARD)"
    ev = [(t, m["message"]) for t, m in log.messages("/events")]
    # the companion never asked for a mode or for arming: the pilot did everything
    assert not any(e == "OFFBOARD accepted" or e.startswith("arm accepted") for _, e in ev)
    assert any(e == "autopilot: RC pilot: mode OFFBOARD accepted" for _, e in ev)
    engage = [t for t, e in ev if e.startswith("pilot switched to OFFBOARD")]
    yields = [t for t, e in ev if e.startswith("pilot took control")]
    assert len(engage) == 2 and len(yields) >= 2
    assert "flying the mission" in next(e for _, e in ev if e.startswith("pilot switched"))
    # it yields within two control periods of the autopilot's mode change
    assert 8.0 <= yields[0] <= 8.0 + 2 * 0.004 + 0.005 and 13.0 <= yields[1] <= 13.013
    ts = engage[1]
    assert 11.0 <= ts <= 11.013
    st = log.arrays("/vehicle/state", ["euler.roll", "euler.pitch", "pos_ned.z"])
    cmd = log.arrays("/command", ["thrust_n", "normalized.roll", "normalized.pitch"])
    i = int(np.searchsorted(st["t"], ts))
    w = (st["t"] >= ts) & (st["t"] <= ts + 1.0)
    dev_roll = np.degrees(np.abs(st["euler.roll"][w] - st["euler.roll"][i]).max())
    dev_pitch = np.degrees(np.abs(st["euler.pitch"][w] - st["euler.pitch"][i]).max())
    dz = np.abs(st["pos_ned.z"][w] - st["pos_ned.z"][i]).max()
    j = int(np.searchsorted(cmd["t"], ts))           # the first command of our control
    thrust_step = abs(cmd["thrust_n"][j] - cmd["thrust_n"][j - 1]) / cmd["thrust_n"][j - 1]
    assert dev_roll < 2.0 and dev_pitch < 2.0, (dev_roll, dev_pitch)
    assert dz < 0.2, dz
    assert thrust_step < 0.03, (cmd["thrust_n"][j - 1], cmd["thrust_n"][j])
    if output == "torque":       # the torque the autopilot's rate loop was applying carries over
        step = abs(cmd["normalized.roll"][j] - cmd["normalized.roll"][j - 1])
        assert abs(cmd["normalized.roll"][j - 1]) > 0.1 and step < 0.1, (cmd["normalized.roll"][j - 1:j + 1])
