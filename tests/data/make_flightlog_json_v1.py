"""How tests/data/flightlog_json_v1.mcap was written: with the JSON writer of commit 621e040 (main), before
the flight log became protobuf. Kept for the record; it needs that commit's companion.flightlog to run."""
import math
from companion.flightlog import FlightLogWriter, run_metadata

w = FlightLogWriter("tests/data/flightlog_json_v1.mcap",
                    run_metadata("scenario3", "frbfnn-adrc", "rate_hz: 1000\n",
                                 now=__import__("datetime").datetime(2026, 12, 13, 8, 0, 0).astimezone()),
                    {"config.yaml": b"rate_hz: 1000\n"})
for i in range(20):
    t = 5.0 + i * 0.001
    w.vehicle_state(t, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3 + i), (1.0, 2.0, -3.0 - 0.01 * i),
                    (0.4, 0.5, 0.6), (0.01 * i, -0.02, 0.5))
    w.setpoint(t, 0.03, -0.04, 0.5, 98.1, (1.0, 2.0, -3.5), None if i < 10 else (0.0, 0.0, -0.5),
               "takeoff" if i < 10 else "path")
    axes = {a: {"z1": 0.1 * k, "z2": 0.2, "z3": 0.3, "nn": 0.4, "u": 0.5, "u_sat": 0.45,
                "u_obs": 0.44, "x_d": 0.05} for k, a in enumerate(("roll", "pitch", "yaw"), 1)}
    if i == 3:
        axes["yaw"]["nn"] = math.nan
    if i % 2:
        w.control_axes(t, axes)
    w.command(t, (0.5, -0.5, 0.1), 98.1, (0.01, -0.01, 0.02, 0.2), "torque")
    w.motors(t, (0.2, 0.21, 0.22, 0.23))
    w.timing(t, 0.001, 0.0001 * (i % 3 + 1), i // 5)
w.event(5.0, "INFO", "mission starts")
w.event(5.01, "WARNING", "SIM: motor 2 fault gain 0.8")
w.event(5.019, "INFO", "flight end: mission complete")
w.attach_at_close("network_adapted.json", b'{"format": "x"}')
w.close()
