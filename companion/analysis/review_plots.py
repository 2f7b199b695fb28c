"""`companion review LOG --out DIR`: PNG plots of one flight log (matplotlib, headless).

  attitude.png   roll, pitch, yaw against the setpoint, and the errors (deg)
  observer.png   per axis the observer's z1, z2, z3 with the measured angle and rate, and the
                 network output nn (and z3 + nn, the residual-fusion estimate)
  commands.png   torque commands (N m), collective thrust (N), motor outputs (0..1)
Fault events (WARNING or worse naming a fault/failure/failsafe, metrics.is_fault_event) are
marked in red and mode/phase events (mode changes, arming, lift-off, end of mission/flight) in
grey dashes on every panel. A channel the log lacks (a real flight has no SITL-only outputs, a px4
flight no controller internals, a truncated log may end before any) leaves its panel with a note
instead of a curve; the plot is written anyway. Read through companion.flightlog's reader only.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from companion.flightlog import FlightLogError, open_log

from .metrics import is_fault_event, nearest_indices, wrap_angle

AXES = ("roll", "pitch", "yaw")
_R2D = 180.0 / math.pi
_MODE_RE = re.compile(r"mode |->|\barmed\b|disarmed|lift-off|mission complete|mission starts|"
                      r"flight end|landing|failsafe", re.IGNORECASE)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _arrays(log, topic, fields):
    """log.arrays, or None when the topic has no messages or lacks a field."""
    if topic not in log.topics() or not log.count(topic):
        return None
    try:
        return log.arrays(topic, fields)
    except FlightLogError:
        return None


def flight_events(log) -> tuple[list, list]:
    """([(t, text)] fault events, [(t, text)] mode/phase events) of the log's /events."""
    faults, modes = [], []
    if "/events" not in log.topics():
        return faults, modes
    for t, e in log.messages("/events"):
        text = str(e.get("message", ""))
        if is_fault_event(e.get("level"), text):
            faults.append((t, text))
        elif _MODE_RE.search(text):
            modes.append((t, text))
    return faults, modes


def _mark(ax, faults, modes, label=False):
    for t, text in modes:
        ax.axvline(t, color="0.55", ls="--", lw=0.7)
    for i, (t, text) in enumerate(faults):
        ax.axvline(t, color="red", lw=1.0, alpha=0.8, label="fault" if label and i == 0 else None)
        if label:
            ax.annotate(text[-40:], (t, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                        color="red", rotation=90, va="top", ha="right")


def _finish(axes, faults, modes, legend=(), **legend_kw):
    """Grid and event marks on every panel (the fault labels on the first), legends where asked."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _mark(ax, faults, modes, label=ax is axes[0])
    for ax in legend:
        _legend(ax, fontsize=7, **legend_kw)


def _legend(ax, **kw):
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _missing(ax, what):
    ax.text(0.5, 0.5, f"no {what} in this log", transform=ax.transAxes, ha="center", va="center",
            color="0.4")


def review_plots(path, out_dir) -> list[Path]:
    """Write the three PNGs for the log at path into out_dir; returns their paths."""
    log = open_log(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    faults, modes = flight_events(log)
    title = f"{Path(path).name}" + ("" if log.complete else f"  (INCOMPLETE: {log.problem})")
    st = _arrays(log, "/vehicle/state", ["euler.roll", "euler.pitch", "euler.yaw",
                                         "rates_frd.p", "rates_frd.q", "rates_frd.r"])
    sp = _arrays(log, "/setpoint", ["roll_d", "pitch_d", "yaw_d", "thrust_n"])
    ca = _arrays(log, "/control/axes", [f"{a}.{k}" for a in AXES for k in ("z1", "z2", "z3", "nn")])
    cmd = _arrays(log, "/command", ["torque_nm.roll", "torque_nm.pitch", "torque_nm.yaw", "thrust_n"])
    mo = _arrays(log, "/motors", ["outputs"])
    written = []

    # attitude against setpoint, and the errors
    fig, axs = plt.subplots(2, 3, figsize=(15, 7), sharex=True, constrained_layout=True)
    for i, a in enumerate(AXES):
        top, bot = axs[0, i], axs[1, i]
        if st is not None:
            top.plot(st["t"], st[f"euler.{a}"] * _R2D, lw=0.8, label=a)
        if sp is not None:
            top.plot(sp["t"], sp[f"{a}_d"] * _R2D, lw=0.8, ls="--", label=f"{a} setpoint")
        if st is not None and sp is not None and len(st["t"]):
            j = nearest_indices(st["t"], sp["t"])
            bot.plot(sp["t"], wrap_angle(sp[f"{a}_d"] - st[f"euler.{a}"][j]) * _R2D, lw=0.8, color="C3")
        else:
            _missing(bot, "state and setpoint pair")
        if st is None and sp is None:
            _missing(top, "attitude")
        top.set_title(f"{a} (deg)")
        bot.set_title(f"{a} error: setpoint - measured (deg)")
        bot.set_xlabel("vehicle time (s)")
        _finish((top, bot), faults, modes, legend=(top,))
    fig.suptitle(f"attitude: {title}")
    written.append(_save(plt, fig, out / "attitude.png"))

    # observer z1..z3 and the network output
    fig, axs = plt.subplots(3, 3, figsize=(15, 9), sharex=True, constrained_layout=True)
    rates = ("p", "q", "r")
    for i, a in enumerate(AXES):
        ax1, ax2, ax3 = axs[0, i], axs[1, i], axs[2, i]
        if ca is None:
            for ax in (ax1, ax2, ax3):
                _missing(ax, "controller internals (/control/axes)")
        else:
            t = ca["t"]
            ax1.plot(t, ca[f"{a}.z1"] * _R2D, lw=0.8, label="z1")
            ax2.plot(t, ca[f"{a}.z2"] * _R2D, lw=0.8, label="z2")
            ax3.plot(t, ca[f"{a}.z3"], lw=0.8, label="z3")
            ax3.plot(t, ca[f"{a}.nn"], lw=0.8, label="network nn")
            ax3.plot(t, ca[f"{a}.z3"] + ca[f"{a}.nn"], lw=0.6, alpha=0.7, label="z3 + nn")
        if st is not None:
            ax1.plot(st["t"], st[f"euler.{a}"] * _R2D, lw=0.6, alpha=0.6, label="measured")
            ax2.plot(st["t"], st[f"rates_frd.{rates[i]}"] * _R2D, lw=0.6, alpha=0.6, label="measured")
        ax1.set_title(f"{a}: z1 angle (deg)")
        ax2.set_title(f"{a}: z2 rate (deg/s)")
        ax3.set_title(f"{a}: z3 disturbance, network (rad/s$^2$)")
        ax3.set_xlabel("vehicle time (s)")
        _finish((ax1, ax2, ax3), faults, modes, legend=(ax1, ax2, ax3))
    fig.suptitle(f"observer and network: {title}")
    written.append(_save(plt, fig, out / "observer.png"))

    # commands and motor outputs
    fig, axs = plt.subplots(3, 1, figsize=(13, 9), sharex=True, constrained_layout=True)
    if cmd is not None:
        for a in AXES:
            axs[0].plot(cmd["t"], cmd[f"torque_nm.{a}"], lw=0.8, label=a)
        axs[1].plot(cmd["t"], cmd["thrust_n"], lw=0.8, label="thrust command")
    else:
        _missing(axs[0], "commands (/command)")
    if sp is not None:
        axs[1].plot(sp["t"], sp["thrust_n"], lw=0.6, ls="--", label="setpoint thrust")
    if mo is not None and mo["outputs"].ndim == 2 and mo["outputs"].shape[1]:
        for k in range(mo["outputs"].shape[1]):
            axs[2].plot(mo["t"], mo["outputs"][:, k], lw=0.7, label=f"motor {k + 1}")
    else:
        _missing(axs[2], "motor outputs (/motors)")
    axs[0].set_title("torque command (N m)")
    axs[1].set_title("collective thrust (N)")
    axs[2].set_title("motor outputs (0..1)")
    axs[2].set_xlabel("vehicle time (s)")
    _finish(tuple(axs), faults, modes, legend=tuple(axs), ncol=4)
    fig.suptitle(f"commands and motors: {title}")
    written.append(_save(plt, fig, out / "commands.png"))
    return written


def _save(plt, fig, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
