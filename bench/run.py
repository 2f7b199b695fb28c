"""Issue 7's table in one command: every figure beside its target, the floors measured in the same run.

    python bench/run.py [--quick] [--json PATH] [--only NAME ...]

--quick: shorter flights and fewer repetitions (the table in about a minute, noisier);
--json PATH: where the figures go (default bench/results.json); --only: run only these parts
(floors control sitl log_share realtime). Prints figures only, no assertions; a part that fails
or whose bench function is not on this branch is reported as n/a with the reason.

Glue only: each figure comes from a function of a bench script (bench_control, bench_loop,
bench_lockstep, bench_plant) or, where it needs a whole flight, from the real CLI run as a
subprocess (its output and its log):
- floors: raw UDP and bare pymavlink exchanges between two processes
  (bench_lockstep.udp_floor / pymavlink_floor) and the plant's physics step
  (bench_plant.bench_advance, scenario 3);
- control: bench_control.attitude_step_us (frbfnn-adrc, 3 axes, online adaptation), wall and CPU;
- sitl: `companion sitl` (scenario 3, lockstep, 1 kHz, logging) as a process: vehicle s per wall s
  of the whole process, its step timing line, log bytes per flight second;
- log_share: bench_loop.log_cpu_share (process CPU per loopback tick with and without the log);
- realtime: bench_loop.pacer_floor (the empty loop) then bench_loop.realtime_flight (companion
  fly against sitl-plant run --realtime).
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path[:0] = [str(ROOT), str(BENCH)]

PARTS = ("floors", "control", "sitl", "log_share", "realtime")


class NotAvailable(Exception):
    """A bench function this figure needs is not on this branch."""


def bench_fn(module: str, name: str):
    fn = getattr(importlib.import_module(module), name, None)
    if fn is None:
        raise NotAvailable(f"bench/{module}.py has no {name}()")
    return fn


# ----------------------------------------------------------------------------- the parts
def floors(quick: bool) -> dict:
    n = 2000 if quick else 10000
    out = {}
    for key, fn in (("udp_exchange_us", "udp_floor"), ("pymavlink_exchange_us", "pymavlink_floor")):
        try:
            out[key] = float(bench_fn("bench_lockstep", fn)(n=n, spin=False))   # blocking: busy-polling loses on shared cores (docs/mavlink.md)
        except NotAvailable as exc:
            out[key] = None
            out[key + "_why"] = str(exc)
    from sitl_plant.airframe import load_airframe
    us, _ = bench_fn("bench_plant", "bench_advance")(load_airframe(), "scenario3", 1.0 if quick else 3.0)
    out["physics_step_us"] = us
    return out


def control(quick: bool) -> dict:
    f = bench_fn("bench_control", "attitude_step_us")
    steps = 5000 if quick else 20000
    return {"wall_us": f("frbfnn-adrc", steps, 3, "wall"), "cpu_us": f("frbfnn-adrc", steps, 3, "cpu")}


_END = re.compile(r"^end: .*?; (\d+) steps, ([\d.]+) s vehicle time in ([\d.]+) s wall.*?"
                  r"step compute median (\d+) us, p99 (\d+) us, missed deadlines (\d+)", re.M)


def _proc_cpu_s(pid: int):
    """(CPU s used so far, parent pid, argv) of a live process from /proc (Linux), or None."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return None
    tick = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / tick, int(fields[1]), [a.decode() for a in argv if a]


class TreeCpu:
    """Samples the CPU of a process and its children every `period_s` while it runs (Linux /proc):
    the last sample of each process approximates its total (at most one period short)."""

    def __init__(self, root_pid: int, period_s: float = 0.2):
        import threading
        self.root, self.period_s, self.cpu, self.kind = root_pid, period_s, {}, {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            kids = {self.root}
            for name in os.listdir("/proc"):
                if name.isdigit() and int(name) != self.root:
                    r = _proc_cpu_s(int(name))
                    if r is not None and r[1] == self.root:
                        kids.add(int(name))
            for pid in kids:
                r = _proc_cpu_s(pid)
                if r is None:
                    continue
                self.cpu[pid] = r[0]
                if r[2]:   # an exited, not yet reaped child has no argv left: keep its kind
                        self.kind[pid] = ("companion" if pid == self.root else
                                      "plant" if any("sitl_plant" in a or "sitl-plant" in a for a in r[2])
                                      else "log writer" if "companion" in " ".join(r[2]) else "other")

    def stop(self) -> dict:
        """CPU s per kind (companion, plant, log writer, other)."""
        self._stop.set()
        self._t.join()
        out: dict = {}
        for pid, s in self.cpu.items():
            kind = self.kind.get(pid, "other")
            out[kind] = out.get(kind, 0.0) + s
        return out


def sitl(quick: bool) -> dict:
    """`companion sitl` (scenario 3, lockstep 1 kHz, logging) as a process, timed whole, with the
    CPU of each of its processes (the companion, the plant, the log writer) per step."""
    with tempfile.TemporaryDirectory() as d:
        args = ["sitl", "--scenario", "scenario3"] + (["--duration", "10"] if quick else [])
        cmd = [sys.executable, "-m", "companion", *args, "--log-dir", d]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        tree = TreeCpu(proc.pid) if os.path.isdir("/proc") else None
        try:
            out, err = proc.communicate(timeout=1800)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
            cpu = tree.stop() if tree is not None else {}
        p = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
        wall = time.perf_counter() - t0
        m = _END.search(p.stdout)
        log = re.search(r"^flight log: (.+\.mcap)$", p.stdout, re.M)
        if p.returncode != 0 or m is None or log is None:
            raise RuntimeError(f"companion sitl exit {p.returncode}: "
                               + " | ".join((p.stdout + p.stderr).strip().splitlines()[-4:]))
        steps, vehicle_s = int(m.group(1)), float(m.group(2))
        size = Path(log.group(1)).stat().st_size
    return {"command": " ".join(["companion", *args]), "process_wall_s": wall,
            "vehicle_s": vehicle_s, "steps": steps, "speed": vehicle_s / wall,
            "wall_us_per_step": wall / steps * 1e6, "loop_wall_s": float(m.group(3)),
            "step_median_us": float(m.group(4)), "step_p99_us": float(m.group(5)),
            "missed": int(m.group(6)), "log_bytes": size, "log_kb_per_s": size / 1024 / vehicle_s,
            "cpu_us_per_step": {k: v / steps * 1e6 for k, v in cpu.items()}}


def log_share(quick: bool) -> dict:
    return bench_fn("bench_loop", "log_cpu_share")(steps=1000 if quick else 5000)


def realtime(quick: bool) -> dict:
    seconds = 10.0 if quick else 60.0
    floor = bench_fn("bench_loop", "pacer_floor")(1000.0, min(seconds, 10.0))
    flight = bench_fn("bench_loop", "realtime_flight")(seconds, 1000.0)
    return {"seconds": seconds, "floor": floor, "flight": flight}


# ----------------------------------------------------------------------------- the table
def _ratio(a, b):
    return a / b if a is not None and b else None


def rows(r: dict) -> list[tuple]:
    """(figure, value text, target text, verdict True/False/None) for every figure of the issue."""
    fl, c, s, ls, rt = (r.get(k) or {} for k in PARTS)
    out = []

    def row(name, value, target, ok, fmt="{:.1f}"):
        text = "n/a" if value is None else (fmt.format(*value) if isinstance(value, tuple) else fmt.format(value))
        out.append((name, text, target, ok if value is not None else None))

    row("control step frbfnn-adrc 3 axes online, median wall / CPU, us",
        (c["wall_us"], c["cpu_us"]) if c else None, "<= 12", c and c["wall_us"] <= 12.0, "{:.1f} / {:.1f}")
    row("loop step in a lockstep flight (CLI 'step compute') med/p99, us",
        (s["step_median_us"], s["step_p99_us"]) if s else None, "<= 40 / <= 150",
        s and s["step_median_us"] <= 40 and s["step_p99_us"] <= 150, "{:.0f} / {:.0f}")
    row("lockstep scenario 3 1 kHz logging, vehicle s / wall s (process)",
        s.get("speed"), ">= 10", s and s["speed"] >= 10, "{:.2f}x")
    floor_us = (fl.get("pymavlink_exchange_us") or 0) + (fl.get("physics_step_us") or 0) \
        if fl.get("pymavlink_exchange_us") else None
    per = _ratio(s.get("wall_us_per_step"), floor_us)
    row("  wall per step / (pymavlink exchange + physics step) floor",
        (s["wall_us_per_step"], floor_us, per) if per else None, "<= 1.5x", per and per <= 1.5,
        "{:.0f} us / {:.0f} us = {:.1f}x")
    row("log size per flight second at 1 kHz, KB", s.get("log_kb_per_s"), "<= 150",
        s and s["log_kb_per_s"] <= 150, "{:.0f}")
    row("logging's share of the loop's CPU (loopback ticks), %",
        100 * ls["log_share"] if ls else None, "<= 10", ls and ls["log_share"] <= 0.10, "{:.0f}")
    f, fe = rt.get("flight") or {}, rt.get("floor") or {}
    pe = _ratio(f.get("period_error_p99_us"), fe.get("period_error_p99_us"))
    row(f"realtime 1 kHz {rt.get('seconds', 0):g} s: period error p99 vs empty loop, us",
        (f["period_error_p99_us"], fe["period_error_p99_us"], pe) if pe else None, "<= 1.2x floor",
        pe and pe <= 1.2, "{:.0f} vs floor {:.0f} = {:.2f}x")
    label = "  missed deadlines per 1000 periods vs empty loop"
    if f.get("deadlines") and fe.get("deadlines") and f.get("missed") is not None:
        per_k = 1000 * f["missed"] / f["deadlines"]
        floor_k = 1000 * fe["missed"] / fe["deadlines"]
        row(label, (per_k, floor_k), "<= 1.2x floor", per_k <= 1.2 * floor_k, "{:.2f} vs {:.2f}")
    else:
        row(label, None, "<= 1.2x floor", None)
    est = 60 * s["process_wall_s"] * (92.5 / s["vehicle_s"]) / (os.cpu_count() or 1) / 60 if s else None
    row("3x4x5 campaign, min (ESTIMATE: 60 x sitl flight / cores)", est, "<= 10", None, "{:.1f}")
    return out


def floor_rows(fl: dict) -> list[tuple]:
    return [(name, "n/a" if fl.get(k) is None else f"{fl[k]:.1f}", fl.get(k + "_why", "floor"))
            for name, k in (("raw UDP exchange between two processes, us", "udp_exchange_us"),
                            ("bare pymavlink exchange between two processes, us", "pymavlink_exchange_us"),
                            ("physics step (scenario 3, advance 1 ms), us", "physics_step_us"))]


def print_table(r: dict) -> None:
    print(f"\nissue 7 figures ({'quick' if r['quick'] else 'full'} run; {r['machine']}; load average "
          f"{r['load_before'][0]:.1f} before, {r['load_after'][0]:.1f} after)")
    table = rows(r)
    w = max(len(t[0]) for t in table) + 2
    print(f"{'figure':<{w}} {'measured':>34}  {'target':<14} verdict")
    for name, value, target, ok in table:
        print(f"{name:<{w}} {value:>34}  {target:<14} {'ok' if ok else 'n/a' if ok is None else 'MISS'}")
    cpu = (r.get("sitl") or {}).get("cpu_us_per_step")
    if cpu:
        print("CPU per lockstep step of that flight, by process (sampled from /proc every 0.2 s): "
              + ", ".join(f"{k} {v:.0f} us" for k, v in sorted(cpu.items()))
              + f"; sum {sum(cpu.values()):.0f} us")
    print("floors (same run):")
    for name, value, note in floor_rows(r.get("floors") or {}):
        print(f"  {name:<{w - 2}} {value:>34}  {note}")
    for k, why in r.get("errors", {}).items():
        print(f"n/a {k}: {why}")


def _strict(v):
    """NaN/inf -> None, so the file is strict JSON."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_strict(x) for x in v]
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short flights: the table in about a minute")
    ap.add_argument("--json", metavar="PATH", default=str(BENCH / "results.json"))
    ap.add_argument("--only", nargs="+", choices=PARTS, metavar="PART", help=f"any of {', '.join(PARTS)}")
    a = ap.parse_args(argv)
    r = {"quick": a.quick, "machine": f"python {platform.python_version()}, {platform.machine()}, "
                                      f"{os.cpu_count()} CPUs", "load_before": os.getloadavg(),
         "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "errors": {}}
    parts = {"floors": floors, "control": control, "sitl": sitl, "log_share": log_share, "realtime": realtime}
    for name in a.only or PARTS:
        t0 = time.perf_counter()
        print(f"measuring {name}...", file=sys.stderr, flush=True)
        try:
            r[name] = parts[name](a.quick)
        except Exception as exc:    # one part failing (a changed bench script, a flight) leaves the rest
            r[name] = None
            r["errors"][name] = f"{type(exc).__name__}: {exc}"
        print(f"  {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    r["load_after"] = os.getloadavg()
    r["table"] = [dict(zip(("figure", "measured", "target", "ok"), t)) for t in rows(r)]
    print_table(r)
    Path(a.json).write_text(json.dumps(_strict(r), indent=2, default=str) + "\n", encoding="utf-8")
    print(f"figures written to {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
