"""The fault-tolerance envelope (beyond the paper): loss of effectiveness alpha from 1 down to 0
on one motor and on the paper's fault pair, with and without liquid, hover-step mission, every
controller; for each the largest fault it survives, beside what the plant's feasibility report
(`sitl-plant params`) says.

The cases are scenario YAML files written into the campaign directory (the plant's own format,
docs/plant.md); feasibility is read from `sitl-plant params --scenario FILE` run as a separate
program (the companion never imports the plant). Survived = the flight stayed in control
(companion.analysis.metrics); "largest fault survived" is the smallest alpha such that this and
every larger alpha of the sweep stayed in control.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import yaml

from .campaign import FlightSpec, plant_args_for

ENVELOPE_DURATION_S = 30.0      # scenario length (longer than the hover-step mission)


def alphas(step: float) -> list:
    """1, 1 - step, ..., down to 0 (0 included when step divides 1)."""
    n = int(round(1.0 / step))
    out = [round(1.0 - k * step, 6) for k in range(n + 1) if 1.0 - k * step > -1e-9]
    return [max(a, 0.0) for a in out]


def parse_motor_set(text: str) -> tuple:
    try:
        motors = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"motor set {text!r}: expected motor numbers 1..4 like '2,3'") from None
    if not motors or any(not 1 <= m <= 4 for m in motors) or len(set(motors)) != len(motors):
        raise ValueError(f"motor set {text!r}: expected distinct motor numbers 1..4")
    return motors


def case_name(motors: tuple, alpha: float, payload_kg: float) -> str:
    return f"loe_m{''.join(map(str, motors))}_a{alpha:.2f}_{payload_kg:g}kg"


def write_case(dir_: Path, motors: tuple, alpha: float, payload_kg: float, fault_t_s: float) -> Path:
    """The scenario file of one envelope case (loe, plant time fault_t_s, no spraying)."""
    dir_.mkdir(parents=True, exist_ok=True)
    name = case_name(motors, alpha, payload_kg)
    data = {"name": name,
            "description": f"envelope: loe alpha {alpha:g} on motors {list(motors)} at "
                           f"{fault_t_s:g} s, {payload_kg:g} kg liquid",
            "duration_s": ENVELOPE_DURATION_S,
            "payload": {"liquid_kg": float(payload_kg)},
            "faults": [{"t": float(fault_t_s), "motors": list(motors), "kind": "loe",
                        "magnitude": float(alpha)}]}
    p = dir_ / f"{name}.yaml"
    text = yaml.safe_dump(data, sort_keys=False)
    if not p.exists() or p.read_text() != text:     # same bytes: the same config hash on a rerun
        p.write_text(text)
    return p


def envelope_plan(cfg, out_dir, *, config_file=None, overrides=None, controllers=None) -> list:
    """FlightSpecs of the sweep (seed 0, hover-step mission unless overridden)."""
    ev = cfg.evaluate
    env = ev.envelope
    ov = {"flight.mission": "hover-step", **(overrides or {})}
    ov = tuple(sorted(ov.items()))
    specs = []
    for motors in (parse_motor_set(s) for s in env.motor_sets):
        for kg in env.payloads_kg:
            for a in alphas(env.alpha_step):
                path = write_case(Path(out_dir) / "scenarios", motors, a, kg, env.fault_t_s)
                for ctl in controllers or ev.controllers:
                    specs.append(FlightSpec(str(path.resolve()), ctl, 0, ov, config_file,
                                            plant_args_for(cfg, 0), ev.trace_hz,
                                            group="envelope", case=(",".join(map(str, motors)), a, kg)))
    return specs


_BALANCED = re.compile(r"balanced max collective\s+([\d.]+) N vs weight\s+([\d.]+) N: margin\s+([+-][\d.]+) N")
_RP_ONLY = re.compile(r"roll/pitch-balanced only:\s+([\d.]+) N \(margin\s+([+-][\d.]+) N\)")
_STAGE = re.compile(r"output stage bound .*?allocation\s+([\d.]+) N \(margin\s+([+-][\d.]+) N\),"
                    r"\s*<= 1\.13 mixer\s+([\d.]+) N \(margin\s+([+-][\d.]+) N\)")
# the plant's limits per case: (record key, row key, table column)
FEASIBILITY = (("balanced_margin_n", "feasible_balanced_to", "feasible to α (all axes balanced)"),
               ("rp_only_margin_n", "feasible_rp_only_to", "feasible to α (yaw let go)"),
               ("allocation_margin_n", "feasible_allocation_to", "feasible to α (PX4 ≥ 1.14 allocation)"),
               ("mixer_margin_n", "feasible_mixer_to", "feasible to α (≤ 1.13 mixer)"))


def _plant_params(scenario) -> subprocess.CompletedProcess:
    """`sitl-plant params --scenario SCENARIO`: the plant program reads its own scenario."""
    cmd = [sys.executable, "-m", "sitl_plant", "params", "--scenario", str(scenario)]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


def _last_line(r: subprocess.CompletedProcess) -> str:
    return ((r.stderr or r.stdout).strip().splitlines() or ["params failed"])[-1]


def scenario_problem(scenario) -> str | None:
    """Why the plant refuses `scenario` (a shipped name or a YAML file): its one line, or None."""
    r = _plant_params(scenario)
    return None if r.returncode == 0 else _last_line(r)


def feasibility(scenario_file) -> dict:
    """From `sitl-plant params --scenario FILE`, the last fault phase: the balanced collective
    margin (N; < 0: no controller can hold hover with yaw held), the roll/pitch-balanced margin
    (N, yaw let go; None when the report has no such line, i.e. the motors are equal) and the
    margins the autopilot's output stage leaves with the yaw demand at its limit (N, PX4 >= 1.14
    allocation and <= 1.13 mixer; None without that line)."""
    r = _plant_params(scenario_file)
    if r.returncode != 0:
        return {"error": [_last_line(r)]}
    last = r.stdout.split(" phase ")[-1]
    b = _BALANCED.search(last)
    rp = _RP_ONLY.search(last)
    st = _STAGE.search(last)
    return {"balanced_margin_n": float(b.group(3)) if b else None,
            "rp_only_margin_n": float(rp.group(2)) if rp else None,
            "allocation_margin_n": float(st.group(2)) if st else None,
            "mixer_margin_n": float(st.group(4)) if st else None}


def envelope_rows(records: list, feas: dict) -> list:
    """Per (motors, payload) and controller: the smallest alpha survived from 1 down, and the
    plant's feasibility limits (smallest alpha with a non-negative margin, both ways)."""
    groups: dict = {}
    for r in records:
        if r.get("group") != "envelope":
            continue
        motors, a, kg = r["case"]
        g = groups.setdefault((motors, kg), {"motors": motors, "payload_kg": kg, "alphas": set(),
                                             "flights": {}})
        g["alphas"].add(a)
        g["flights"][(r["controller"], a)] = r
    rows = []
    for (motors, kg), g in groups.items():
        al = sorted(g["alphas"], reverse=True)
        row = {"motors": motors, "payload_kg": kg, "alphas": al, "survived_to": {}, "failed": {}}
        controllers = sorted({c for c, _ in g["flights"]}, key=lambda c: list(g["flights"]).index(
            next(k for k in g["flights"] if k[0] == c)))
        for c in controllers:
            best = None
            for a in al:
                rec = g["flights"].get((c, a))
                if rec is None or rec.get("error") or not rec.get("in_control"):
                    if rec is not None and rec.get("error"):
                        row["failed"].setdefault(c, []).append(a)
                    break
                best = a
            row["survived_to"][c] = best
        for key, name, _ in FEASIBILITY:
            best = None
            for a in al:
                f = feas.get((motors, a, kg), {})
                m = f.get(key)
                if m is None and key != "balanced_margin_n":
                    m = f.get("balanced_margin_n")     # equal motors (or an older report): the same limit
                if m is None or m < 0:
                    break
                best = a
            row[name] = best
        rows.append(row)
    return rows


def envelope_markdown(rows: list) -> str:
    if not rows:
        return ""
    controllers = []
    for r in rows:
        for c in r["survived_to"]:
            if c not in controllers:
                controllers.append(c)
    head = (["loe on motors", "liquid kg"] + [f"{c}: survives to α" for c in controllers]
            + [column for _, _, column in FEASIBILITY])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def a(v):
        return "none" if v is None else f"{v:.2f}"
    for r in rows:
        cells = [r["motors"], f"{r['payload_kg']:g}"] + [a(r["survived_to"].get(c)) for c in controllers]
        cells += [a(r.get(name)) for _, name, _ in FEASIBILITY]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
