"""Take-off from where the vehicle really is: lift-off time, tilt at lift-off and the torque
commanded on the ground, over start offsets, attitude-sensor biases and payloads.

Each case is one `companion sitl` flight (plant and companion as separate processes, lockstep
1 kHz) of the paper mission, cut after --duration vehicle seconds, read back from its MCAP log
(companion/analysis/takeoff.py); tilts are true tilts (the scenario's sensor bias taken out of
the logged attitude). "nominal" is the same payload started on the first waypoint's
ground point with ideal sensors; "dt_nominal" is the lift-off delay against it.

    python bench/takeoff.py [--duration 12] [--jobs 2] [--controller frbfnn-adrc]
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import itertools
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from companion.analysis.takeoff import takeoff_metrics
from companion.flightlog import open_log

OFFSETS_M = ((0.0, 0.0), (0.05, 0.0), (0.3, -0.2), (1.0, 0.0), (0.0, 1.0))
BIASES_DEG = (0.0, 1.0)
PAYLOADS_KG = (0.0, 8.0)


def scenario(offset, bias_deg: float, liquid_kg: float) -> dict:
    return {"name": f"takeoff_{offset[0]:g}_{offset[1]:g}_{bias_deg:g}deg_{liquid_kg:g}kg",
            "duration_s": 120,
            "initial": {"pos_ned": [offset[0], offset[1], 0.0], "yaw_deg": 0.0},
            "payload": {"liquid_kg": liquid_kg},
            "sensors": {"bias": {"attitude_rad": math.radians(bias_deg)}}}


def fly(case, workdir: Path, duration_s: float, controller: str) -> dict:
    offset, bias, liquid = case
    sc = scenario(offset, bias, liquid)
    path = workdir / f"{sc['name']}.yaml"
    path.write_text(yaml.safe_dump(sc))
    logs = workdir / sc["name"]
    cmd = [sys.executable, "-m", "companion", "sitl", "--scenario", str(path), "--controller", controller,
           "--duration", str(duration_s), "--log-dir", str(logs)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    mcaps = sorted(logs.glob("*.mcap"))
    if not mcaps:
        return {"case": case, "error": f"exit {r.returncode}: {r.stderr.strip()[-300:]}"}
    m = takeoff_metrics(open_log(mcaps[-1]), attitude_bias_rad=math.radians(bias))
    m["case"] = case
    m["exit"] = r.returncode
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0, help="vehicle seconds flown per case")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--controller", default="frbfnn-adrc")
    args = ap.parse_args(argv)
    cases = list(itertools.product(OFFSETS_M, BIASES_DEG, PAYLOADS_KG))
    with tempfile.TemporaryDirectory(prefix="takeoff-") as tmp, \
            cf.ThreadPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(lambda c: fly(c, Path(tmp), args.duration, args.controller), cases))
    nominal = {r["case"][2]: r.get("liftoff_s") for r in rows
               if r["case"][0] == (0.0, 0.0) and r["case"][1] == 0.0}
    print(f"controller {args.controller}, paper mission, {args.duration:g} s per case "
          f"(lift-off = {0.05:g} m above the start)")
    print(f"{'offset_m':>12} {'bias_deg':>8} {'load_kg':>7} {'liftoff_s':>9} {'dt_nominal_s':>12} "
          f"{'tilt_deg':>8} {'max_tilt_0.5s':>13} {'ground_torque_Nm':>16}")
    worst = 0.0
    for r in rows:
        off, bias, liquid = r["case"]
        if "error" in r:
            print(f"{str(off):>12} {bias:8g} {liquid:7g}  {r['error']}")
            continue
        lift = r["liftoff_s"]
        dt = lift - nominal.get(liquid, math.nan) if lift == lift else math.inf
        worst = max(worst, abs(dt))
        print(f"{f'{off[0]:g},{off[1]:g}':>12} {bias:8g} {liquid:7g} {lift:9.3f} {dt:12.3f} "
              f"{r['liftoff_tilt_deg']:8.2f} {r['liftoff_max_tilt_deg']:13.2f} {r['ground_torque_nm']:16.1f}")
    print(f"worst lift-off delay against nominal: {worst:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
