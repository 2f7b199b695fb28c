"""MAVSDK, a MAVLink client written by others, flies the plant unchanged (docs/interop.md).

The plant runs as a separate process in --realtime mode on a free UDP port; MAVSDK's own
``mavsdk_server`` (bundled in the ``mavsdk<4`` wheel, spawned by ``System.connect``) listens on
that port. Only the public MAVSDK API is used: discover, read attitude and position telemetry,
arm, set one offboard attitude setpoint (level, thrust above hover) and start offboard at once,
as MAVSDK's own examples do (MAVSDK re-sends it at 20 Hz from then on), check the climb and the
attitude, stop offboard (MAVSDK switches to HOLD), land, wait for the disarm. A second test runs
that unmodified "one setpoint, start() at once" flow ten times in a row against one plant.

Every wait has a timeout only so that a broken link fails the test instead of hanging it; no
assertion is about speed.
"""
from __future__ import annotations

import asyncio
import math
import os
import signal
import socket
import subprocess
import sys
import warnings

import pytest

with warnings.catch_warnings():
    # mavsdk 3.17.4 announces its rename to 'mavsdk-grpc' on import; we pin mavsdk<4 on purpose.
    warnings.simplefilter("ignore", FutureWarning)
    from mavsdk import System
    from mavsdk.offboard import Attitude, OffboardError
    from mavsdk.telemetry import FlightMode

from netutil import free_port, stop_process
from sitl_plant.airframe import load_airframe

pytestmark = [
    pytest.mark.interop,
    # mavsdk 3.17.4's System.connect uses importlib.resources.path to find mavsdk_server
    pytest.mark.filterwarnings("ignore:path is deprecated:DeprecationWarning"),
]

STEP_TIMEOUT_S = 10.0        # guard per step against a hung link (wall s), not a speed check
CLIMB_TARGET_DOWN_M = -0.5   # NED down: the vehicle must rise above 0.5 m
MAX_TILT_DEG = 5.0           # |roll|, |pitch| while climbing on a level setpoint
THRUST_OVER_HOVER = 1.15     # offboard thrust = 1.15 x hover thrust (0.15 g upward)
START_CYCLES = 10            # MAVSDK's unmodified offboard flow, this many times in a row
# between cycles: wait past COM_OF_LOSS_T (1 s default) so that each start() finds the signal lost
# and has only the one setpoint its own cycle sent (realtime plant: simulated s ~ wall s)
SIGNAL_LOST_WAIT_S = 1.5


def hover_thrust_normalised() -> float:
    """Collective thrust that holds the empty vehicle, on the 0..1 scale of SET_ATTITUDE_TARGET:
    1.0 = 4 motors at full thrust (docs/architecture.md). 26.8 kg * 9.8 / 480 N = 0.547."""
    af = load_airframe()
    return af.mass_kg * af.gravity_m_s2 / (4.0 * af.max_thrust_n)


async def first(stream, predicate=lambda _x: True, timeout_s: float = STEP_TIMEOUT_S):
    """First item of an async telemetry stream that satisfies predicate (fails on timeout)."""
    async def scan():
        async for item in stream:
            if predicate(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except asyncio.TimeoutError:
        pytest.fail(f"no matching telemetry within {timeout_s:g} s")


async def collect(stream, into: list) -> None:
    async for item in stream:
        into.append(item)


def parse_counters(out: str) -> dict:
    line = [ln for ln in out.splitlines() if "counters " in ln][-1]
    return {k: int(v) for k, v in (kv.split("=") for kv in line.split("counters ")[1].split())}


async def fly_with_mavsdk(mav_port: int, grpc_port: int) -> dict:
    drone = System(port=grpc_port)
    seen = {}
    try:
        # mavsdk_server opens its gRPC port only once it has discovered a system
        await asyncio.wait_for(drone.connect(system_address=f"udpin://127.0.0.1:{mav_port}"), 20.0)
        await first(drone.core.connection_state(), lambda s: s.is_connected)

        # telemetry on the ground
        seen["euler0"] = await first(drone.telemetry.attitude_euler())
        seen["quat0"] = await first(drone.telemetry.attitude_quaternion())
        seen["pv0"] = await first(drone.telemetry.position_velocity_ned())
        seen["health"] = await first(drone.telemetry.health(),
                                     lambda h: h.is_home_position_ok and h.is_armable)
        seen["mode0"] = await first(drone.telemetry.flight_mode())

        await drone.action.arm()
        await first(drone.telemetry.armed(), lambda a: a)

        thrust = THRUST_OVER_HOVER * hover_thrust_normalised()
        attitudes: list = []
        recorder = asyncio.ensure_future(collect(drone.telemetry.attitude_euler(), attitudes))
        # MAVSDK's examples: one setpoint, then start() at once (no stream of ours first)
        await drone.offboard.set_attitude(Attitude(0.0, 0.0, seen["euler0"].yaw_deg, thrust))
        await drone.offboard.start()
        seen["mode_offboard"] = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD)
        seen["pv_climb"] = await first(drone.telemetry.position_velocity_ned(),
                                       lambda pv: pv.position.down_m < CLIMB_TARGET_DOWN_M)
        recorder.cancel()
        seen["attitudes"] = attitudes

        await drone.offboard.stop()   # MAVSDK: stop streaming, DO_SET_MODE AUTO.LOITER (HOLD)
        seen["mode_hold"] = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD)
        await drone.action.land()     # MAV_CMD_NAV_LAND -> AUTO.LAND
        seen["mode_land"] = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.LAND)
        await first(drone.telemetry.armed(), lambda a: not a, timeout_s=20.0)   # touchdown + COM_DISARM_LAND
        seen["pv_end"] = await first(drone.telemetry.position_velocity_ned())
    finally:
        drone._stop_mavsdk_server()   # the only way mavsdk 3.x offers to end the server it spawned
    return seen


async def start_stop_cycles(mav_port: int, grpc_port: int, cycles: int) -> list:
    """MAVSDK's unmodified flow `cycles` times on the ground, disarmed (PX4 switches to OFFBOARD
    disarmed too): set one attitude setpoint, offboard.start() at once, see OFFBOARD, stop()
    (-> HOLD), wait until the plant's offboard signal is lost. -> one result string per cycle."""
    drone = System(port=grpc_port)
    results = []
    try:
        await asyncio.wait_for(drone.connect(system_address=f"udpin://127.0.0.1:{mav_port}"), 20.0)
        await first(drone.core.connection_state(), lambda s: s.is_connected)
        await first(drone.telemetry.health(), lambda h: h.is_home_position_ok and h.is_armable)
        yaw = (await first(drone.telemetry.attitude_euler())).yaw_deg
        for _ in range(cycles):
            await asyncio.sleep(SIGNAL_LOST_WAIT_S)
            await drone.offboard.set_attitude(Attitude(0.0, 0.0, yaw, 0.0))
            try:
                await drone.offboard.start()
            except OffboardError as exc:
                results.append(str(exc))
                continue
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD)
            await drone.offboard.stop()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD)
            results.append("SUCCESS")
    finally:
        drone._stop_mavsdk_server()
    return results


def run_against_plant(tmp_path, session) -> tuple:
    """Start a realtime plant on a free port (until stopped), run session(mav_port, grpc_port)
    under asyncio, SIGTERM the plant. -> (session's result, plant output)."""
    mav_port, grpc_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_STREAM)
    plant_out = tmp_path / "plant.out"
    with open(plant_out, "w") as out:
        plant = subprocess.Popen(
            [sys.executable, "-m", "sitl_plant", "run", "--scenario", "hover", "--realtime",
             "--connect", f"udpout:127.0.0.1:{mav_port}"],
            stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path, env=dict(os.environ))
        try:
            result = asyncio.run(session(mav_port, grpc_port))
        finally:
            stop_process(plant, signal.SIGTERM, 10.0)
    return result, plant_out.read_text()


def test_mavsdk_unmodified_offboard_start_works_ten_times_in_a_row(tmp_path):
    """PX4 makes OFFBOARD available with the first valid setpoint (OffboardChecks): MAVSDK's
    start() right after one set_attitude() must never be refused."""
    results, text = run_against_plant(
        tmp_path, lambda m, g: start_stop_cycles(m, g, START_CYCLES))
    assert results == ["SUCCESS"] * START_CYCLES, f"{results}\n{text}"
    counters = parse_counters(text)
    assert counters["setpoints_rejected"] == 0, text


def test_mavsdk_flies_the_plant_in_offboard_attitude(tmp_path):
    seen, text = run_against_plant(tmp_path, fly_with_mavsdk)

    # on the ground: level, at the origin, quaternion normalised
    e0, q0, pv0 = seen["euler0"], seen["quat0"], seen["pv0"]
    assert abs(e0.roll_deg) < 1.0 and abs(e0.pitch_deg) < 1.0
    assert math.isclose(math.sqrt(q0.w ** 2 + q0.x ** 2 + q0.y ** 2 + q0.z ** 2), 1.0, abs_tol=1e-3)
    assert abs(pv0.position.down_m) < 0.05 and abs(pv0.position.north_m) < 0.05
    assert seen["mode0"] != FlightMode.OFFBOARD

    # climbed on the offboard attitude setpoint, staying level
    assert seen["pv_climb"].position.down_m < CLIMB_TARGET_DOWN_M
    assert seen["pv_climb"].velocity.down_m_s < 0.0
    assert len(seen["attitudes"]) >= 10, "attitude telemetry stopped during offboard"
    worst = max(max(abs(a.roll_deg), abs(a.pitch_deg)) for a in seen["attitudes"])
    assert worst < MAX_TILT_DEG, f"tilted {worst:.2f} deg on a level setpoint"

    # landed and disarmed at the end
    assert seen["pv_end"].position.down_m > -0.05

    # MAVSDK's traffic was all well-formed, addressed to us, and within range
    counters = parse_counters(text)
    assert counters["bad_data"] == 0 and counters["wrong_target"] == 0, text
    assert counters["setpoints_rejected"] == 0 and counters["setpoints_clamped"] == 0, text
    assert counters["setpoints_received"] > 0, text
