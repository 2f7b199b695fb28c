"""Flight-log figures: size per flight second, the caller's cost per tick, the writer's sustained
rate and CPU, the loop's step with and without logging, read-back time.

    python bench/bench_flightlog.py [--json-log OLD.mcap] [--ticks N] [--steps N]

Each figure is a function returning numbers (bench/run.py calls them):
- ``log_size(json_log)``: re-writes the content of a JSON-format flight log (the format before
  protobuf, e.g. a default ``companion sitl`` flight at 1 kHz) through today's writer: KB per
  flight second of both files, same content.
- ``caller_cost(ticks)``: what the control thread pays per tick for the loop's six logging
  calls (state, setpoint, axes, command, motors, timing): CPU time of the calling thread (so a
  loaded machine's waits do not count), median of 5 runs, us.
- ``sustained(ticks)``: ticks pushed as fast as the writer takes them (queue large enough that
  none drop), until close() has written the file: ticks/s, and the CPU the writing cost per tick
  in the writer process (measured after it has exited: RUSAGE_CHILDREN) and in this process.
- ``loop_step(steps, rate_hz)``: a real FlightLoop (frbfnn-adrc, real CompanionLink sending
  every setpoint over UDP) paced at rate_hz, with a writer and with none: wall time of step()
  (median / p99, us), this process's CPU per step and the writer process's (us); logging's share
  of the loop's CPU = (CPU per step with - without) / with, for this process.
- ``read_back(path)``: open_log + flight_metrics of a log, s.
- ``size_breakdown(path)``: where a log's bytes go: the file's KB per flight second, the `/tick`
  messages' raw bytes and what zstd's strongest level (19) makes of them alone, MCAP's message
  index, and each reader-stream field as one float32 column compressed alone (level 19), i.e.
  roughly the bytes per tick that field's content costs (``--breakdown LOG.mcap``).
Figures taken while others load the machine are noisy: rerun on a quiet one.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import resource
import socket
import statistics
import tempfile
import time
from pathlib import Path

from companion.analysis import flight_metrics
from companion.flightlog import FlightLogWriter, open_log
from companion.flightlog.reader import scan_log

Q, W, P, V, E = (0.999, 0.01, -0.02, 0.03), (0.1, 0.2, 0.3), (1.0, 2.0, -3.0), (0.4, 0.5, 0.6), \
    (0.01, 0.02, 0.5)
_LOG_STREAMS = ("/vehicle/state", "/setpoint", "/control/axes", "/command", "/motors", "/timing",
                "/events")


def tick(w: FlightLogWriter, t: float, i: int = 0) -> None:
    """The six calls FlightLoop.step makes per tick (the axes dict built as the loop builds it)."""
    s = 1e-4 * (i % 97)
    w.vehicle_state(t, Q, (0.1 + s, 0.2, 0.3), P, V, (0.01 + s, 0.02, 0.5))
    w.setpoint(t, 0.03, -0.04, 0.5, 98.1, P, (0.0, 0.0, 0.0), "path")
    w.control_axes(t, {name: {"z1": 0.1 + s, "z2": 0.2, "z3": 0.3, "nn": 0.4, "u": 0.5,
                              "u_sat": 0.45, "u_obs": 0.44, "x_d": 0.05}
                       for name in ("roll", "pitch", "yaw")})
    w.command(t, (0.5, -0.5, 0.1), 98.1, (0.01, -0.01, 0.02, 0.2), "torque")
    w.motors(t, (0.2, 0.21, 0.22, 0.23))
    w.timing(t, 0.001, 0.0001 + s * 1e-3, 0)


def caller_cost(ticks: int = 20000) -> dict:
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for r in range(5):
            w = FlightLogWriter(Path(d) / f"cost{r}.mcap", {}, queue_size=6 * ticks + 10)  # old JSON writer: items, not ticks
            t0 = time.thread_time()            # this thread's CPU: what the control thread pays
            for i in range(ticks):
                tick(w, i * 1e-3, i)
            runs.append((time.thread_time() - t0) / ticks)
            w.close()
            assert w.dropped == 0
    return {"tick_us": statistics.median(runs) * 1e6}


def sustained(ticks: int = 100000) -> dict:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "sustained.mcap"
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu0 = time.process_time()
        w = FlightLogWriter(path, {"run": {"scenario": "bench", "controller": "bench"}},
                            queue_size=6 * ticks + 10)  # old JSON writer: items, not ticks
        t0 = time.perf_counter()
        for i in range(ticks):
            tick(w, i * 1e-3, i)
        t_enqueue = time.perf_counter() - t0
        w.close()
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        child = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
        return {"ticks": ticks, "dropped": w.dropped, "wall_s": wall, "enqueue_s": t_enqueue,
                "ticks_per_s": ticks / wall, "messages": w.messages_written,
                "mb": path.stat().st_size / 1e6,
                "writer_process_cpu_us_per_tick": child / ticks * 1e6,
                "this_process_cpu_us_per_tick": cpu / ticks * 1e6}


def loop_step(steps: int = 3000, rate_hz: float = 1000.0, controller: str = "frbfnn-adrc",
              rounds: int = 3) -> dict:
    """Alternating rounds (without, with, without, with...) so that a machine whose load drifts
    biases neither side; CPU summed over the rounds, step times pooled."""
    from companion.config import build_control_params, parse_config
    from companion.control import Mission, PositionController, make_attitude_controller
    from companion.link import CompanionLink
    from companion.loop import FlightLoop
    from bench_loop import hover_sample as sample     # bench/ is on the path of its scripts

    acc = {False: ([], 0.0, 0.0), True: ([], 0.0, 0.0)}
    period = 1.0 / rate_hz
    dt_ms = max(1, int(round(1000 / rate_hz)))
    for with_log in [False, True] * rounds:
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        sink.setblocking(False)
        cfg = parse_config({}, {"controller.name": controller, "loop.rate_hz": rate_hz})
        params = build_control_params(cfg)
        link = CompanionLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}", heartbeat_hz=1.0)
        with tempfile.TemporaryDirectory() as d:
            w = FlightLogWriter(Path(d) / "loop.mcap", {}) if with_log else None
            loop = FlightLoop(link, make_attitude_controller(controller, params, period),
                              PositionController(params), Mission(params), w, cfg, params.vehicle)
            loop.start_mission()
            samples = [sample(k, dt_ms) for k in range(steps)]
            step_s = []
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu0 = time.process_time()
            t_next = time.perf_counter() + period
            for k in range(steps):
                delay = t_next - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)           # paced like a flight: the writer works meanwhile
                t0 = time.perf_counter()
                loop.step(samples[k])
                step_s.append(time.perf_counter() - t0)
                t_next += period
                if k % 256 == 0:
                    with contextlib.suppress(BlockingIOError):
                        while sink.recv(4096):
                            pass
            cpu = time.process_time() - cpu0
            if w is not None:
                w.close()
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            child = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
        link.close()
        sink.close()
        prev = acc[with_log]
        acc[with_log] = (prev[0] + step_s[200:], prev[1] + cpu, prev[2] + child)
    out = {}
    for with_log, (step_s, cpu, child) in acc.items():
        st = sorted(step_s)
        n = steps * rounds
        out["with" if with_log else "without"] = {
            "median_us": st[len(st) // 2] * 1e6, "p99_us": st[int(0.99 * (len(st) - 1))] * 1e6,
            "process_cpu_us_per_step": cpu / n * 1e6, "writer_process_cpu_us_per_step": child / n * 1e6}
    a, b = out["with"]["process_cpu_us_per_step"], out["without"]["process_cpu_us_per_step"]
    out["logging_share_of_loop_cpu"] = (a - b) / a if a > 0 else math.nan
    return out


def log_size(json_log) -> dict:
    """Re-write the content of a JSON-format log through today's writer; KB per flight second."""
    json_log = Path(json_log)
    with tempfile.TemporaryDirectory() as d:
        dst = Path(d) / "rewritten.mcap"
        w = FlightLogWriter(dst, {"run": {"scenario": "rewrite"}}, queue_size=1 << 18)
        span = [math.inf, -math.inf]

        def xyz(v):
            return None if v is None else (v["x"], v["y"], v["z"])

        def rpy(v):
            return v["roll"], v["pitch"], v["yaw"]

        def on(topic, t_ns, m):
            t = t_ns / 1e9
            span[0], span[1] = min(span[0], t), max(span[1], t)
            if topic == "/vehicle/state":
                q, r = m["quat"], m["rates_frd"]
                w.vehicle_state(t, (q["w"], q["x"], q["y"], q["z"]), (r["p"], r["q"], r["r"]),
                                xyz(m["pos_ned"]), xyz(m["vel_ned"]), rpy(m["euler"]))
            elif topic == "/setpoint":
                w.setpoint(t, m["roll_d"], m["pitch_d"], m["yaw_d"], m["thrust_n"],
                           xyz(m["pos_ned_d"]), xyz(m["vel_ned_d"]), m["phase"])
            elif topic == "/control/axes":
                w.control_axes(t, m)
            elif topic == "/command":
                n = m["normalized"]
                w.command(t, rpy(m["torque_nm"]), m["thrust_n"],
                          (n["roll"], n["pitch"], n["yaw"], n["thrust"]), m["mode"])
            elif topic == "/motors":
                w.motors(t, m["outputs"])
            elif topic == "/timing":
                w.timing(t, m["period_s"], m["compute_s"], m["missed"])
            elif topic == "/events":
                w.event(t, m["level"], m["message"])

        scan_log(json_log, on, _LOG_STREAMS)
        w.close()
        flight_s = span[1] - span[0]
        return {"flight_s": flight_s, "json_kb_per_s": json_log.stat().st_size / flight_s / 1e3,
                "protobuf_kb_per_s": dst.stat().st_size / flight_s / 1e3,
                "dropped": w.dropped, "encode_errors": w.encode_errors}


def read_back(path) -> dict:
    t0 = time.perf_counter()
    log = open_log(path)
    t1 = time.perf_counter()
    m = flight_metrics(path)
    t2 = time.perf_counter()
    return {"open_log_s": t1 - t0, "flight_metrics_s": t2 - t1, "vehicle_s": m["duration_s"],
            "ticks": log.count("/timing")}


def size_breakdown(path) -> dict:
    """Bytes per tick of a protobuf log, whole and per field (see the module docstring)."""
    import numpy as np
    import zstandard
    from mcap.reader import make_reader
    path = Path(path)
    z = zstandard.ZstdCompressor(level=19)
    ticks, n_msgs = [], 0
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages():
            n_msgs += 1
            if ch.topic == "/tick":
                ticks.append(msg.data)
    if not ticks:
        raise SystemExit(f"{path}: no /tick messages (not a protobuf flight log?)")
    n = len(ticks)
    log = open_log(path)
    t = [t for t, _ in log.messages("/timing")]
    flight_s = t[-1] - t[0]
    raw = b"".join(ticks)
    fields = {}
    for stream in ("/vehicle/state", "/setpoint", "/control/axes", "/command", "/motors", "/timing"):
        cols: dict = {}

        def walk(key, v):
            if isinstance(v, dict):
                for k, x in v.items():
                    walk(f"{key}.{k}", x)
            elif isinstance(v, (list, tuple)):
                for i, x in enumerate(v):
                    walk(f"{key}[{i}]", x)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                cols.setdefault(key, []).append(v)

        for _, m in log.messages(stream):
            walk(stream, m)
        for key, vals in cols.items():
            fields[key] = len(z.compress(np.asarray(vals, dtype=np.float32).tobytes())) / n
    return {"flight_s": flight_s, "ticks": n, "file_kb_per_s": path.stat().st_size / flight_s / 1e3,
            "tick_raw_b": len(raw) / n, "tick_zstd19_b": len(z.compress(raw)) / n,
            "index_kb_per_s": 16 * n_msgs / flight_s / 1e3, "field_b_per_tick": fields}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json-log", help="a JSON-format flight log (1 kHz) for the size figure")
    ap.add_argument("--ticks", type=int, default=100000, help="sustained-rate ticks")
    ap.add_argument("--calls", type=int, default=20000, help="caller-cost ticks per run")
    ap.add_argument("--steps", type=int, default=3000, help="loop steps per round and variant")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--breakdown", metavar="LOG", help="only: where this protobuf log's bytes go")
    args = ap.parse_args()
    if args.breakdown:
        b = size_breakdown(args.breakdown)
        print(f"{args.breakdown}: {b['file_kb_per_s']:.1f} KB per flight s ({b['ticks']} ticks in "
              f"{b['flight_s']:.1f} s); /tick {b['tick_raw_b']:.1f} B raw, "
              f"{b['tick_zstd19_b']:.1f} B at zstd level 19 alone; message index "
              f"{b['index_kb_per_s']:.1f} KB/s")
        print("each field alone, float32, zstd level 19 (B per tick; derived fields the reader puts "
              "back, e.g. u_sat and x_d, are listed too but not stored):")
        for k, v in sorted(b["field_b_per_tick"].items(), key=lambda kv: -kv[1]):
            print(f"  {v:6.2f}  {k}")
        return
    if args.json_log:
        s = log_size(args.json_log)
        print(f"log size, same content ({s['flight_s']:.1f} s flight): JSON "
              f"{s['json_kb_per_s']:.0f} KB per flight s -> protobuf {s['protobuf_kb_per_s']:.1f} "
              f"KB per flight s (target <= 150)")
    c = caller_cost(args.calls)
    print(f"caller cost on the control thread: {c['tick_us']:.2f} us per tick (6 calls)")
    s = sustained(args.ticks)
    print(f"writer sustained: {s['ticks_per_s']:,.0f} ticks/s ({s['ticks']} ticks, {s['mb']:.1f} MB, "
          f"{s['messages']} messages, dropped {s['dropped']}); CPU per tick: writer process "
          f"{s['writer_process_cpu_us_per_tick']:.1f} us, control process "
          f"{s['this_process_cpu_us_per_tick']:.1f} us")
    lp = loop_step(args.steps, args.rate_hz)
    for k in ("without", "with"):
        r = lp[k]
        print(f"loop step {k:7s} logging at {args.rate_hz:g} Hz: median {r['median_us']:.1f} us, "
              f"p99 {r['p99_us']:.1f} us, CPU per step: this process "
              f"{r['process_cpu_us_per_step']:.1f} us, writer process "
              f"{r['writer_process_cpu_us_per_step']:.1f} us")
    print(f"logging's share of the loop's CPU: {100 * lp['logging_share_of_loop_cpu']:.1f} % "
          f"(target <= 10 %)")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "rb.mcap"
        with FlightLogWriter(p, {"run": {"scenario": "bench", "controller": "bench"}},
                             queue_size=6 * 92_500 + 10) as w:
            for i in range(92_500):               # the default flight: 92.5 s at 1 kHz
                tick(w, i * 1e-3, i)
        r = read_back(p)
        print(f"read-back of 92.5 s at 1 kHz ({p.stat().st_size / 1e6:.1f} MB): open_log "
              f"{r['open_log_s']:.2f} s, flight_metrics {r['flight_metrics_s']:.2f} s")


if __name__ == "__main__":
    main()
