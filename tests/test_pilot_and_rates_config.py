"""The plant's scheduled RC pilot (sitl_plant/pilot.py), the hand-over reference and integrator
(companion/control/handover.py), and the rates/autonomy config keys."""
import pytest

from companion.config import ConfigError, load_config
from companion.control.handover import HoldHere, vertical_integrator_for
from sitl_plant.autopilot import modes
from sitl_plant.config_errors import ConfigError as PlantConfigError
from sitl_plant.pilot import PilotSchedule, parse_pilot


def test_pilot_schedule_sorted_and_each_action_once():
    acts = parse_pilot([{"t": 3.0, "mode": "POSCTL"}, {"t": 1.0, "arm": True},
                        {"t": 1.0, "mode": "OFFBOARD"}])
    s = PilotSchedule(acts)
    assert s.due(0.5) == []
    first = s.due(1.0)
    assert [(a.kind, a.value) for a in first] == [("arm", True), ("mode", modes.OFFBOARD)]
    assert s.due(2.0) == [] and [a.value for a in s.due(10.0)] == [modes.POSCTL] and s.due(11.0) == []


@pytest.mark.parametrize("bad, key", [
    ([{"t": 1.0}], "pilot[0]"), ([{"t": 1.0, "mode": "RATTITUDE"}], "pilot[0].mode"),
    ([{"t": 1.0, "arm": "yes"}], "pilot[0].arm"), ([{"t": -1.0, "arm": True}], "pilot[0].t"),
    ({"t": 1.0}, "pilot")])
def test_pilot_schedule_bad_entries_name_the_key(bad, key):
    with pytest.raises(PlantConfigError) as e:
        parse_pilot(bad)
    assert e.value.key == key


def test_vertical_integrator_gives_the_measured_thrust_by_hand():
    # m 30 kg, g 9.8, hover thrust 294 N level, falling at 0.2 m/s (vz +0.2), kp_vel_z 3:
    # iz = g - kv (0 - vz) - T cos / m = 9.8 + 0.6 - 9.8 = 0.6
    assert vertical_integrator_for(294.0, 1.0, 0.2, 30.0, 9.8, 3.0, 4.0) == pytest.approx(0.6)
    assert vertical_integrator_for(0.0, 1.0, 0.0, 30.0, 9.8, 3.0, 4.0) == 4.0      # clamped
    ref = HoldHere((1.0, 2.0, -3.0), 0.5).reference(12.0)
    assert ref == ((1.0, 2.0, -3.0), (0.0, 0.0, 0.0), 0.5, "hold")


def test_rates_and_autonomy_config():
    cfg = load_config(None, {"output.mode": "rates"})
    assert cfg.rate_loop == ((0.077, 0.077, 0.43), (1.5, 1.5, 0.8))
    assert load_config(None).rate_loop is None
    assert cfg.autonomous(sitl=True) and not cfg.autonomous(sitl=False)
    assert load_config(None, {"flight.autonomous": "always"}).autonomous(sitl=False)
    assert not load_config(None, {"flight.autonomous": "never"}).autonomous(sitl=True)
    with pytest.raises(ConfigError, match="no rates output") as e:
        load_config(None, {"output.mode": "rates", "controller.name": "px4"})
    assert e.value.key == "output.mode"
    with pytest.raises(ConfigError) as e:
        load_config(None, {"output.rate_loop_tau_s": [0.08, 0.0, 0.4]})
    assert e.value.key == "output.rate_loop_tau_s[1]"
    with pytest.raises(ConfigError) as e:
        load_config(None, {"flight.autonomous": "yes"})
    assert e.value.key == "flight.autonomous"
