"""`sitl-plant` command line (thin shell).

    sitl-plant run --scenario scenario3 [--lockstep|--realtime] [--rate-hz 1000]
                   [--connect udpout:127.0.0.1:14540] [--duration S] [--seed N] [--speed-report]
                   [--parent-pid PID] [--signing-key HEX|@FILE [--signing-state FILE]]
                   [--lockstep-spin-s S]
                   [--start-spread-m R] [--start-spread-yaw-deg D] [--sensor-noise CH=SIGMA,...]
                   [--esc-streams]
    sitl-plant params [--scenario S ...]

`run` runs until SIGINT or SIGTERM (or, with --parent-pid, until that process is gone) unless
--duration limits it. Bad arguments or a bad scenario: a one-line message on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys

from mavwire.pipe_guard import guard_console

from .autopilot import mav  # noqa: F401  (first: forces MAVLink 2 before pymavlink loads)
from .scenario import scenario_names

EXIT_USAGE = 2
# --lockstep-spin-s: the longest busy-poll of a lockstep wait (the companion's loop.lockstep_spin_s)
DEFAULT_SPIN_S = 0.0   # 0 = always block (docs/mavlink.md "Lockstep waits")
MAX_SPIN_S = 0.01


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def _tick_rate(text: str) -> float:
    """--rate-hz: 1000/N Hz for a whole N, returned exact. Every message carries its tick's time
    in whole ms (time_boot_ms), so another period would stamp jittered or repeated times
    (400 Hz: 2, 3, 2, 3 ms; 2 kHz: two ticks per stamp, and lockstep would accept a stale
    setpoint). Physics finer than 1 ms is the airframe's max_step_s, not the tick."""
    v = _positive(text)
    n = 1000.0 / v
    if v > 1000.0 or abs(n - round(n)) > 1e-4 * n:
        lo, hi = max(math.floor(n), 1), max(math.ceil(n), 1)
        alt = f"{1000.0 / lo:.6g}" if lo == hi else f"{1000.0 / lo:.6g} or {1000.0 / hi:.6g}"
        raise argparse.ArgumentTypeError(
            f"must be 1000/N Hz for a whole N (ticks are stamped in whole ms); {v:g} Hz is a "
            f"{n:g} ms tick: use {alt} Hz")
    return 1000.0 / round(n)


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _spin_s(text: str) -> float:
    v = _non_negative(text)
    if v > MAX_SPIN_S:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_SPIN_S:g} s, got {text!r}")
    return v


def _signing_key(text: str) -> bytes:
    """--signing-key HEX|@FILE -> the 32-byte key; the error names the problem, never the key."""
    from mavwire.signing import SigningKeyError, parse_key
    try:
        return parse_key(text)
    except SigningKeyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _noise(text: str) -> dict:
    """--sensor-noise attitude_rad=0.0035,gyro_rad_s=0.0052 -> {channel: sigma} (channels and
    ranges are checked against the scenario's sensor rules when it loads)."""
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected CHANNEL=SIGMA, got {item!r}") from None
        if not sep:
            raise argparse.ArgumentTypeError(f"expected CHANNEL=SIGMA, got {item!r}")
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl-plant", description="PX4-compatible SITL quadrotor plant")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the plant and its MAVLink endpoint")
    r.add_argument("--scenario", default="hover",
                   help=f"a shipped scenario ({', '.join(scenario_names())}) or a YAML file (default hover)")
    clock = r.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                       help="wait for the companion's setpoint at every state sample (default)")
    clock.add_argument("--realtime", dest="lockstep", action="store_false", help="pace by the wall clock")
    r.add_argument("--rate-hz", type=_tick_rate, default=1000.0,
                   help="ticks per simulated second, 1000/N for a whole N (default 1000)")
    r.add_argument("--connect", default=mav.DEFAULT_CONNECT, help="pymavlink connection string, or a serial device /dev/ttyX[,BAUD] (default baud 921600)")
    r.add_argument("--duration", type=_non_negative, default=0.0,
                   help="stop after this many simulated seconds (default 0: run until SIGINT or "
                        "SIGTERM, as PX4 SITL does, with either clock)")
    r.add_argument("--seed", type=int, default=0,
                   help="seed of the sensor noise and of the start spread (default 0)")
    r.add_argument("--start-spread-m", type=_non_negative, default=0.0, metavar="R",
                   help="move the start by a seeded horizontal offset within R m (default 0)")
    r.add_argument("--start-spread-yaw-deg", type=_non_negative, default=0.0, metavar="D",
                   help="turn the start by a seeded yaw offset within +-D deg (default 0)")
    r.add_argument("--sensor-noise", type=_noise, default=None, metavar="CH=SIGMA,...",
                   help="white-noise sigma per sensor channel, replacing the scenario's "
                        "(attitude_rad, gyro_rad_s, accel_m_s2, pos_m, vel_m_s)")
    r.add_argument("--esc-streams", action="store_true",
                   help="stream ESC_INFO and ESC_STATUS from the start at PX4's onboard 10 Hz "
                        "(default: off until a client sets their interval)")
    r.add_argument("--lockstep-timeout", type=_positive, default=2.0,
                   help="wall s without a setpoint before lockstep free-runs (default 2)")
    r.add_argument("--lockstep-start-timeout", type=_positive, default=30.0, metavar="S",
                   help="lockstep: wall s to wait at the first tick for the partner's first "
                        "setpoint (repeating that tick's streams every second) before free-running "
                        "(default 30)")
    r.add_argument("--lockstep-spin-s", type=_spin_s, default=DEFAULT_SPIN_S, metavar="S",
                   help="lockstep: busy-poll for the setpoint at most S wall s before blocking "
                        "(adaptive; stops while spins rarely pay off); 0 = always block "
                        f"(default {DEFAULT_SPIN_S:g})")
    r.add_argument("--autopilot-params", default=None, metavar="YAML",
                   help="YAML mapping overriding autopilot parameters (COM_OF_LOSS_T, MC_ROLL_P, ...)")
    r.add_argument("--speed-report", action="store_true", help="print simulated s per wall s every 5 s")
    r.add_argument("--parent-pid", type=int, default=None, metavar="PID",
                   help="stop when this process (the one that started us) is gone")
    r.add_argument("--signing-key", type=_signing_key, default=None, metavar="HEX|@FILE",
                   help="MAVLink 2 signing: 64 hex digits or @FILE holding them; sign everything "
                        "sent, refuse unsigned, badly signed and replayed input (default: unsigned)")
    r.add_argument("--signing-state", default=None, metavar="FILE",
                   help="with --signing-key: keep the signing timestamps (ours and each sender's) "
                        "in FILE, saved every second and at exit, read at start, so a packet "
                        "captured before a restart is refused as a replay after it (MAVLink 2 "
                        "signing, Timestamp Handling; default: none kept)")
    r.add_argument("--verbose", action="store_true", help="full details of a config error")
    pr = sub.add_parser("params", help="print airframe numbers and per-scenario thrust margins")
    pr.add_argument("--verbose", action="store_true", help="full details of a config error")
    pr.add_argument("--scenario", action="append", default=[], help="scenario name or path (repeatable)")
    return p


def _fail(msg, verbose: bool = False) -> int:
    """One line on stderr: 'FILE:LINE:COL: problem' when the error has a place, else
    'sitl-plant: error: problem'; --verbose adds the parser's full message."""
    where = getattr(msg, "where", None)
    print(f"{where}: {msg}" if where else f"sitl-plant: error: {msg}", file=sys.stderr)
    details = getattr(msg, "details", "")
    if verbose and details:
        print(details, file=sys.stderr)
    return EXIT_USAGE


def cmd_params(args) -> int:
    from .airframe import load_airframe
    from .config_errors import ConfigError
    from .report import params_report
    from .scenario import load_scenario
    try:
        af = load_airframe()
        scenarios = [load_scenario(s) for s in args.scenario]
    except ConfigError as e:
        return _fail(e, args.verbose)
    except OSError as e:
        return _fail(str(e))
    print(params_report(af, scenarios))
    return 0


PARENT_POLL_S = 0.2


def _watch_parent(pid: int, stop) -> None:
    """Call stop() once `pid` is no longer our parent: when the process that started us dies
    (even by SIGKILL) we are re-parented, so getppid() changes. A daemon thread polls it."""
    import os
    import threading
    import time

    def watch():
        while os.getppid() == pid:
            time.sleep(PARENT_POLL_S)
        print(f"sitl-plant: parent process {pid} is gone; stopping", flush=True)
        stop()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _close(conn) -> None:
    try:
        conn.close()
    except Exception:   # pymavlink's close of a closed link
        pass


def _signing_state(guard, path):
    """--signing-state FILE: restore the guard from it, then save it every second (a
    StateSaver, stopped at exit). ValueError (one line) for a bad file or no --signing-key."""
    if path is None:
        return None
    if guard is None:
        raise ValueError("--signing-state needs --signing-key")
    from mavwire.signing_state import SigningStateFile, StateSaver
    state = SigningStateFile(path)
    saved = state.load(guard.fingerprint)      # SigningStateError is a ValueError
    guard.restore(saved)
    print(f"sitl-plant: signing state {path}: " + (
        f"restored ({len(saved.streams)} streams, {'clean exit' if saved.clean else 'periodic save'})"
        if saved is not None else "none yet"), flush=True)
    return StateSaver(guard, state, on_error=lambda text: print(
        f"sitl-plant: warning: {text}", file=sys.stderr, flush=True)).start()


def cmd_run(args) -> int:
    from .autopilot.endpoint import MavlinkEndpoint
    from .autopilot.flight_controller import FlightController
    from .autopilot.params import load_autopilot_params
    from .config_errors import ConfigError
    from .scenario import load_scenario, vary_initial, with_sensor_noise
    from .sim import SimLoop
    from .vehicle import Vehicle
    try:
        sc = load_scenario(args.scenario)
        af = sc.airframe_model()          # airframe.yaml with the scenario's airframe: overrides
        if args.sensor_noise:
            sc = with_sensor_noise(sc, args.sensor_noise)
        sc = vary_initial(sc, args.seed, args.start_spread_m, args.start_spread_yaw_deg)
        ap_params = load_autopilot_params(args.autopilot_params, base=sc.autopilot)
    except ConfigError as e:
        return _fail(e, args.verbose)
    except OSError as e:
        return _fail(str(e))
    try:
        conn = mav.open_link(args.connect, signing_key=args.signing_key)
    except Exception as e:  # pymavlink raises many types for a bad connection string
        return _fail(f"--connect {args.connect!r}: {e}")
    try:
        saver = _signing_state(getattr(conn, "signing_guard", None), args.signing_state)
    except ValueError as e:
        _close(conn)
        return _fail(str(e))
    vehicle = Vehicle(af, sc, seed=args.seed)
    fc = FlightController(af, ap_params)
    ep = MavlinkEndpoint(conn, fc, inject_fault=vehicle.inject_fault, tick_s=1.0 / args.rate_hz,
                         home_ned=sc.initial_pos_ned, esc=vehicle.esc_sample,
                         esc_streams=args.esc_streams)
    from .pilot import PilotSchedule
    loop = SimLoop(vehicle, fc, ep, rate_hz=args.rate_hz, lockstep=args.lockstep,
                   lockstep_timeout_s=args.lockstep_timeout, spin_s=args.lockstep_spin_s,
                   start_timeout_s=args.lockstep_start_timeout,
                   pilot=PilotSchedule(sc.pilot) if sc.pilot else None)
    signal.signal(signal.SIGINT, loop.request_stop)
    signal.signal(signal.SIGTERM, loop.request_stop)
    duration = args.duration   # 0: until stopped (SIGINT/SIGTERM, or --parent-pid gone)
    if args.parent_pid is not None:
        _watch_parent(args.parent_pid, loop.request_stop)
    clock = "lockstep" if args.lockstep else "realtime"
    until = f"for {duration:g} simulated s" if duration else "until stopped"
    signed = ", signed" if args.signing_key is not None else ""
    if args.start_spread_m or args.start_spread_yaw_deg:
        x, y, _ = sc.initial_pos_ned
        signed += f", start ({x:.3f}, {y:.3f}) m yaw {sc.initial_yaw_deg:.2f} deg (seed {args.seed})"
    print(f"sitl-plant: scenario {sc.name}, {clock}, {args.rate_hz:g} Hz, {args.connect}{signed}, {until}",
          flush=True)
    report = None
    if args.speed_report:
        def report(st):
            print(f"sitl-plant: t = {st.sim_s:.1f} s, speed {st.speed:.2f} sim s/wall s", flush=True)
    stats = loop.run(duration or None, report=report)
    if saver is not None:
        saver.stop()                      # the last timestamps, marked clean
    _close(conn)
    print(f"sitl-plant: simulated {stats.sim_s:.3f} s in {stats.wall_s:.3f} s wall "
          f"(speed {stats.speed:.2f} sim s/wall s, {stats.exchanges} lockstep exchanges)")
    if args.lockstep:
        print(f"sitl-plant: lockstep waits: {loop.spin.summary()}", flush=True)
    print(f"sitl-plant: ground: {ground_summary(vehicle.ground_events)}")
    print(f"sitl-plant: airborne: {loop.airborne.summary()}")
    print("sitl-plant: counters " + " ".join(f"{k}={v}" for k, v in ep.counters.items()), flush=True)
    return 0


def ground_summary(events) -> str:
    """The plant's end report on ground contact: touchdowns, hard landings, a tip-over."""
    if not events:
        return "no touchdown"
    n = {k: sum(1 for e in events if e[1] == k) for k in ("touchdown", "hard landing", "tip-over")}
    worst = max(events, key=lambda e: e[2])
    text = (f"{n['touchdown'] + n['hard landing']} touchdowns, {n['hard landing']} hard landings, "
            f"fastest {worst[2]:.2f} m/s at {worst[0]:.2f} s")
    return text + (", TIPPED OVER" if n["tip-over"] else "")


def main(argv=None) -> int:
    if argv is None:             # a process of its own: a closed console pipe drops output, not the plant
        guard_console()
    parser = build_parser()
    args = parser.parse_args(argv)   # argparse exits with code 2 on bad arguments
    if args.command == "params":
        return cmd_params(args)
    return cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
