"""Issue 20's two absurd configurations, end to end: `companion sitl --config bad.yaml` refuses them
with the config-error exit code and one line naming the key, before a plant starts or a log is
written (before, 1e12 kg climbed to 1019 m and tumbled; 1e12 N never lifted off).
The same for a plant scenario whose airframe is absurd (`sitl-plant run`)."""
import subprocess
import sys

import pytest

from companion.flight import EXIT_BAD_INPUT

ABSURD = [
    ("vehicle:\n  mass_kg: 1e12\n",
     "2:3: vehicle.mass_kg: must be in [0.02, 1000] kg (a 27 g Crazyflie 2.1 to a 600 kg passenger "
     "multirotor), got 1e+12"),
    ("vehicle:\n  thrust_max_n: 1e12\n",
     "2:3: vehicle.thrust_max_n: thrust-to-weight vehicle.thrust_max_n/((vehicle.mass_kg + "
     "vehicle.payload_kg)*vehicle.gravity_mps2) = 3.807e+09 must be in [1.25, 10]"),
]


@pytest.mark.parametrize("text, message", ABSURD)
def test_companion_sitl_refuses_an_absurd_config_before_anything_flies(tmp_path, text, message):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    logs = tmp_path / "logs"
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--config", str(cfg), "--mission",
                        "hover-step", "--scenario", "hover", "--log-dir", str(logs)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == EXIT_BAD_INPUT, p.stdout + p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()] and "Traceback" not in p.stderr
    assert p.stderr.startswith(f"{cfg}:{message}"), p.stderr
    assert p.stdout == ""                   # no plant line, no take-off, no status
    assert not logs.exists()                # no flight log, no plant output: nothing flew


@pytest.mark.parametrize("airframe, message", [
    ("{mass_kg: 1e12}", "airframe.mass_kg: must be in [0.02, 1000] kg"),
    ("{max_thrust_n: 1e12}", "airframe.max_thrust_n: thrust-to-weight"),
])
def test_the_plant_refuses_an_absurd_airframe_in_one_line(tmp_path, airframe, message):
    sc = tmp_path / "absurd.yaml"
    sc.write_text(f"name: absurd\nairframe: {airframe}\n")
    p = subprocess.run([sys.executable, "-m", "sitl_plant", "run", "--scenario", str(sc), "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()] and "Traceback" not in p.stderr
    assert message in p.stderr and p.stdout == "", p.stderr
