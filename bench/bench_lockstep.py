"""Lockstep speed: fly a hover against `python -m sitl_plant run --lockstep` in a separate process
and print simulated seconds per wall second (and the plant's own figure).

    python bench/bench_lockstep.py [--sim-s 10] [--attitude-us 1000 4000] [--rate-hz 1000]

--attitude-us sets ATTITUDE/LOCAL_POSITION_NED intervals: 1000 at 1 kHz = one exchange per physics tick.
"""
import argparse
import math
import select
import signal
import subprocess
import sys
import time

from sitl_plant.autopilot.mav import force_mavlink2, mavutil

HOVER = 26.8 * 9.8 / 480.0
RP_MAX = 2 * 0.74 / math.sqrt(2) * 120.0


def fly(sim_s: float, attitude_us: int, rate_hz: float) -> None:
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=191)
    force_mavlink2(conn)
    port = conn.port.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--lockstep",
                             "--rate-hz", str(rate_hz), "--connect", f"udpout:127.0.0.1:{port}",
                             "--duration", "0"], stdout=subprocess.PIPE, text=True)
    mav = conn.mav
    lp = None
    armed_at = None
    phase = "intervals"
    t_ms = 0
    wall0 = sim0 = None
    exchanges = 0
    try:
        while True:
            select.select([conn.port], [], [], 0.5)
            data = conn.recv()
            if not data:
                continue
            for m in mav.parse_buffer(data) or ():
                typ = m.get_type()
                if typ == "HEARTBEAT" and phase == "intervals":
                    for mid in (30, 32):
                        mav.command_long_send(1, 1, 511, 0, mid, attitude_us, 0, 0, 0, 0, 0)
                    phase = "stream"
                elif typ == "LOCAL_POSITION_NED":
                    lp = m
                elif typ == "ATTITUDE" and phase != "intervals":
                    t_ms = m.time_boot_ms
                    thrust = 0.0
                    if lp is not None and armed_at is not None:
                        thrust = HOVER * (1 + (1.5 * (lp.z + 2.0) + 2.0 * lp.vz) / 9.8)
                    kp, kd = 2.28 * 36 / RP_MAX, 2.28 * 9.6 / RP_MAX
                    mav.set_actuator_control_target_send(t_ms * 1000, 0, 1, 1, [
                        -kp * m.roll - kd * m.rollspeed, -kp * m.pitch - kd * m.pitchspeed,
                        -m.yaw - m.yawspeed, min(max(thrust, 0.0), 1.0), 0, 0, 0, 0])
                    exchanges += 1
                    if phase == "stream" and t_ms >= 1000:
                        mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
                        mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                        phase, armed_at = "fly", t_ms
                    elif phase == "fly" and t_ms >= armed_at + 3000 and wall0 is None:
                        wall0, sim0, exchanges = time.perf_counter(), t_ms, 0   # measure from here (hovering)
                    elif wall0 is not None and t_ms >= sim0 + sim_s * 1000:
                        wall = time.perf_counter() - wall0
                        sim = (t_ms - sim0) / 1000
                        print(f"attitude interval {attitude_us} us, rate {rate_hz:g} Hz: {sim:.1f} sim s in "
                              f"{wall:.2f} wall s = {sim / wall:.2f} sim s/wall s, "
                              f"{exchanges / wall:.0f} exchanges/s, {1e6 * wall / exchanges:.0f} us/exchange, "
                              f"z = {lp.z:.2f} m")
                        return
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        for line in out.splitlines():
            if "speed" in line:
                print("   plant:", line.replace("sitl-plant: ", ""))
        conn.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim-s", type=float, default=10.0)
    ap.add_argument("--attitude-us", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    a = ap.parse_args()
    for us in a.attitude_us:
        fly(a.sim_s, us, a.rate_hz)


if __name__ == "__main__":
    main()
