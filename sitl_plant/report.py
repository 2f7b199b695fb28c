"""The ``params`` report: airframe, derived numbers, hover figures, and per-scenario thrust margins.

``params_report(airframe, scenarios) -> str`` (the CLI that prints it lives elsewhere).
Hover feasibility with faults: roll balance F1+F4 = F2+F3 and pitch balance F1+F3 = F2+F4 force
F1 = F2 = a and F3 = F4 = b; yaw balance k(F1+F2-F3-F4) = 0 forces a = b. So the largest
fully balanced collective thrust is 4·min_i F_i,max, and with roll/pitch balance only (yaw left
unbalanced) it is 2·min(F1,F2)_max + 2·min(F3,F4)_max with yaw residual 2k(a - b).
A negative margin (balanced max - weight) means no controller can hold hover in that phase.

The autopilot's output stage bounds it further (allocation_limit; docs/plant.md "Control allocation").
Motor i is taken linear, F_i = alpha_i c_i with alpha_i = F_i,max/F_max and c_i its commanded thrust;
roll/pitch balance still forces F1 = F2 = a, F3 = F4 = b, and the commanded yaw split
S = c1 + c2 - c3 - c4 is what the stage lets through:
- <= 1.13 mixer: yaw is shed (scaled to [0, 1] of the demand), never reversed: S between 0 and the
  demand, toward balance. One motor at alpha: F(1 + 3 alpha) (c1 = F, S = 0).
- PX4 >= 1.14 (MC_AIRMODE 0): yaw is kept and thrust reduced; the controller's yaw demand balances yaw
  when it can (|S_bal| <= 4 Y_max: the all-axes-balanced bound, PX4 will not trade yaw for thrust), else
  it saturates and the top motor's yaw is cut at the 15 % margin: |S| = 4 min(Y_max, 0.15 F).
  Y_max = k_y/(4k) per motor, the wire's yaw 1.0 (docs/architecture.md).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Iterable, List, Union

from .airframe import MOTOR_LAYOUT, Airframe
from .faults import MotorFault, apply_fault, phases
from .scenario import Scenario, load_scenario, scenario_names
from .slosh import pendulum_length, slosh_params

__all__ = ["params_report", "phase_table", "balanced_limits", "allocation_limit", "loe_alpha_bound", "load_scenario", "scenario_names"]

LOADED_KG = 8.0   # the paper's liquid load (scenarios 1 and 3), kg


def _describe(f: MotorFault, c_r: float) -> str:
    if f.healthy:
        return "healthy"
    parts = []
    if f.off:
        parts.append("off")
    if f.stuck_rad_s is not None:
        parts.append(f"stuck {f.stuck_rad_s:.1f} rad/s")
    if f.gain != 1.0:
        parts.append(f"gain b*={f.gain:g}")
    if f.bias_rad_s != 0.0:
        parts.append(f"bias {f.bias_rad_s / c_r:+g}·C_R")
    if f.loe_alpha != 1.0 or f.loe_offset_n != 0.0:
        parts.append(f"loe {f.loe_alpha:g}F{f.loe_offset_n:+g}N")
    return ", ".join(parts)


def balanced_limits(fmax: List[float], k: float) -> tuple:
    """(full balance max collective N, roll/pitch-only max collective N, its yaw residual N m)."""
    a = min(fmax[0], fmax[1])   # motors 1, 2 (CCW)
    b = min(fmax[2], fmax[3])   # motors 3, 4 (CW)
    return 4.0 * min(fmax), 2.0 * a + 2.0 * b, 2.0 * k * (a - b)


def _max_a_plus_b(halfplanes):
    """max a + b over the polygon {p a + q b <= r for (p, q, r)} (a 2-variable LP: its best vertex), or
    None if it is empty."""
    best = None
    for i in range(len(halfplanes)):
        for j in range(i + 1, len(halfplanes)):
            (p1, q1, r1), (p2, q2, r2) = halfplanes[i], halfplanes[j]
            det = p1 * q2 - p2 * q1
            if abs(det) < 1e-12:
                continue
            a, b = (r1 * q2 - r2 * q1) / det, (p1 * r2 - p2 * r1) / det
            if all(p * a + q * b <= r + 1e-9 * (1.0 + abs(r)) for p, q, r in halfplanes):
                best = a + b if best is None else max(best, a + b)
    return best


def allocation_limit(fmax: List[float], f_max_n: float, yaw_max_per_motor_n: float, stage: str) -> float:
    """Max collective (N) with roll/pitch balanced that the output stage delivers (module docstring);
    stage 'px4' (>= 1.14 allocation, MC_AIRMODE 0) or 'mixer' (<= 1.13)."""
    alpha = [max(f, 0.0) / f_max_n for f in fmax]
    # c_i = a/alpha_i for a working motor; a stopped one forces its pair's thrust to 0, its command free:
    # S = ka a - kb b + [0, free_a] - [0, free_b]
    ka = sum(1.0 / x for x in alpha[:2] if x > 0.0)
    kb = sum(1.0 / x for x in alpha[2:] if x > 0.0)
    free_a = f_max_n * sum(1 for x in alpha[:2] if x <= 0.0)
    free_b = f_max_n * sum(1 for x in alpha[2:] if x <= 0.0)
    ua = 0.0 if free_a else min(fmax[0], fmax[1], f_max_n)
    ub = 0.0 if free_b else min(fmax[2], fmax[3], f_max_n)
    y4 = 4.0 * yaw_max_per_motor_n
    if stage == "px4":
        m = min(ua, ub)
        s_bal = ka * m - kb * m
        if not (free_a or free_b) and abs(s_bal) <= y4:
            return 4.0 * m                      # yaw balanced within the demand's reach
        y = 4.0 * min(yaw_max_per_motor_n, 0.15 * f_max_n)
        windows = [(y, y), (-y, -y)]            # saturated demand cut at the margin
    else:
        windows = [(0.0, y4), (-y4, 0.0)]       # shed toward 0, never reversed
    box = [(-1.0, 0.0, 0.0), (1.0, 0.0, ua), (0.0, -1.0, 0.0), (0.0, 1.0, ub)]
    best = 0.0
    for s_lo, s_hi in windows:
        # S > 0 is asked when the CCW pair is short (a <= b), S < 0 when the CW pair is
        order = (1.0, -1.0, 0.0) if s_lo >= 0.0 else (-1.0, 1.0, 0.0)
        yaw = [(ka, -kb, s_hi + free_b), (-ka, kb, -(s_lo - free_a))]
        v = _max_a_plus_b(box + yaw + [order])
        if v is not None:
            best = max(best, 2.0 * v)
    return best


def loe_alpha_bound(af: Airframe, weight_n: float, bound: str) -> float:
    """Smallest alpha of ONE motor's loss of effectiveness (F = alpha F_cmd) at which the bound's max
    collective still reaches the weight: 'balanced', 'yaw_free', 'mixer', 'px4' (bisection)."""
    f = af.max_thrust_n
    y = af.yaw_torque_limit_nm / (4.0 * af.yaw_moment_per_thrust_m)

    def top(alpha):
        fm = [alpha * f, f, f, f]
        if bound == "balanced":
            return balanced_limits(fm, af.yaw_moment_per_thrust_m)[0]
        if bound == "yaw_free":
            return balanced_limits(fm, af.yaw_moment_per_thrust_m)[1]
        return allocation_limit(fm, f, y, bound)

    if top(1.0) < weight_n:
        return math.nan
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if top(mid) >= weight_n else (mid, hi)
    return hi


def phase_table(af: Airframe, sc: Scenario) -> List[dict]:
    """Per fault phase: time range, liquid at its start, weight, each motor's max thrust/margin."""
    c_r, w_b, w_max = af.motor_gain_rad_s, af.motor_idle_rad_s, af.omega_max_rad_s
    rows = []
    for t0, t1, active in phases(sc.faults, sc.duration_s):
        liquid = sc.liquid_at(t0)
        mass = af.mass_kg + liquid
        weight = mass * af.gravity_m_s2
        w_hover = af.hover_speed_rad_s(mass)
        faults = [MotorFault() for _ in range(4)]
        for ev in active:
            for m in ev.motors:
                # 'stuck' without a throttle freezes omega_ss; assume it was at hover speed
                apply_fault(faults[m - 1], ev.kind, ev.magnitude, ev.offset_n, c_r, w_b, w_hover)
        fmax = [f.max_thrust(c_r, w_b, w_max, af.thrust_coeff, af.max_thrust_n) for f in faults]
        need = weight / 4.0
        sig = []
        for f in faults:   # throttle this motor needs for F = W/4 (inf: cannot)
            w_need = math.sqrt(need / (af.thrust_coeff * f.loe_alpha)) if f.loe_alpha > 0 else math.inf
            if f.loe_alpha > 0 and f.loe_offset_n:
                w_need = math.sqrt(max(need - f.loe_offset_n, 0.0) / (af.thrust_coeff * f.loe_alpha))
            if f.off or f.stuck_rad_s is not None or w_need > w_max:
                sig.append(math.nan)
            else:
                sig.append((w_need - w_b - f.bias_rad_s) / (f.gain * c_r))
        full, rp, yaw_res = balanced_limits(fmax, af.yaw_moment_per_thrust_m)
        y = af.yaw_torque_limit_nm / (4.0 * af.yaw_moment_per_thrust_m)
        px4 = allocation_limit(fmax, af.max_thrust_n, y, "px4")
        mixer = allocation_limit(fmax, af.max_thrust_n, y, "mixer")
        rows.append(dict(px4_max_n=px4, px4_margin_n=px4 - weight, mixer_max_n=mixer, mixer_margin_n=mixer - weight,t0=t0, t1=t1, liquid_kg=liquid, mass_kg=mass, weight_n=weight,
                         faults=[_describe(f, c_r) for f in faults], fmax_n=fmax,
                         margin_n=[fm - need for fm in fmax], sigma_needed=sig,
                         balanced_max_n=full, balanced_margin_n=full - weight,
                         rp_max_n=rp, rp_margin_n=rp - weight, rp_yaw_residual_nm=yaw_res))
    return rows


def params_report(airframe: Airframe, scenarios: Iterable[Union[Scenario, str]] = ()) -> str:
    af = airframe
    L: List[str] = []
    add = L.append
    add("Airframe (paper Table 1)")
    add(f"  m        {af.mass_kg:10.4g} kg        airframe + empty tank")
    add(f"  g        {af.gravity_m_s2:10.4g} m/s^2")
    add("  J        diag({:.4g}, {:.4g}, {:.4g}) kg m^2".format(*af.inertia_kg_m2))
    add(f"  d        {af.arm_length_m:10.4g} m         motor to centre")
    add(f"  C_m      {af.drag_torque_coeff:10.4g} N m/(rad/s)^2")
    add(f"  C_R      {af.motor_gain_rad_s:10.5g} rad/s     omega_ss = C_R sigma + omega_b")
    add(f"  omega_b  {af.motor_idle_rad_s:10.5g} rad/s")
    add(f"  T_m      {af.motor_time_constant_s:10.4g} s")
    add(f"  J_m      {af.rotor_inertia_kg_m2:10.4g} kg m^2")
    add(f"  rotor reaction torque -J_m dOmega_g/dt: "
        f"{'on (decided)' if af.rotor_reaction_torque else 'off (Eq. 2 as printed)'}")
    add(f"  k_y      {af.yaw_torque_limit_nm:10.4g} N m       yaw torque limit (decided)")
    add(f"  K        {af.max_thrust_n:10.4g} N         one motor at full throttle (decided)")
    add("Derived")
    add(f"  c_T = K/(C_R+omega_b)^2   {af.thrust_coeff:.4e} N/(rad/s)^2")
    add(f"  k = C_m/c_T               {af.yaw_moment_per_thrust_m:.5f} m")
    add(f"  l = d/sqrt(2)             {af.moment_arm_m:.5f} m")
    add(f"  omega_max = C_R+omega_b   {af.omega_max_rad_s:.2f} rad/s")
    add(f"  idle thrust (sigma=0)     {af.idle_thrust_n:.2f} N per motor")
    add("Hover (balanced, no faults)")
    add("  load      mass kg  throttle  omega rad/s  thrust/motor N  thrust/weight")
    for name, liq in (("empty", 0.0), (f"{LOADED_KG:g} kg", LOADED_KG)):
        m = af.mass_kg + liq
        add(f"  {name:8s} {m:8.2f} {af.hover_throttle(m):9.4f} {af.hover_speed_rad_s(m):12.2f}"
            f" {m * af.gravity_m_s2 / 4:15.2f} {af.thrust_to_weight(m):14.3f}")
    add("Torque limits")
    add(f"  roll/pitch 2 l F_max      {af.roll_pitch_torque_max_nm:.2f} N m")
    add(f"  yaw k_y (autopilot)       {af.yaw_torque_limit_nm:.2f} N m")
    add(f"  yaw physical 2 k F_max    {af.yaw_torque_physical_max_nm:.2f} N m")
    add("Fault tolerance: smallest alpha of ONE motor's loss of effectiveness (F = alpha F_cmd) that can hold hover")
    add("  load     all axes balanced  yaw let go  <= 1.13 mixer  PX4 >= 1.14 allocation (MC_AIRMODE 0)")
    for name, liq in (("empty", 0.0), (f"{LOADED_KG:g} kg", LOADED_KG)):
        w = (af.mass_kg + liq) * af.gravity_m_s2
        b = [loe_alpha_bound(af, w, k) for k in ("balanced", "yaw_free", "mixer", "px4")]
        add(f"  {name:8s} {b[0]:17.3f} {b[1]:11.3f} {b[2]:14.3f} {b[3]:11.3f}")
    for sc in scenarios:
        if isinstance(sc, str):
            sc = load_scenario(sc)
        add("")
        add(f"Scenario {sc.name}: {sc.duration_s:g} s, liquid {sc.liquid_kg:g} kg,"
            f" spray {sc.spray_rate_kg_s:g} kg/s from {sc.spray_start_s:g} s")
        if sc.liquid_kg > 0:
            sp = slosh_params(sc.liquid_kg, sc.tank.lx_m, sc.tank.ly_m, af.gravity_m_s2,
                              sc.tank.damping_ratio)
            add(f"  tank {sc.tank.lx_m:g} x {sc.tank.ly_m:g} m at FRD {tuple(sc.tank.offset_frd_m)} m:"
                f" fill h {sp.fill_height_m:.3f} m, slosh omega_s {sp.x.omega_rad_s:.2f} rad/s"
                f" ({sp.x.omega_rad_s / (2 * math.pi):.2f} Hz), m1 {sp.x.mass_kg:.2f} kg,"
                f" pendulum {pendulum_length(sp.x.omega_rad_s, af.gravity_m_s2):.3f} m,"
                f" zeta {sp.damping_ratio:g}")
        dry = (phase_table(af, dataclasses.replace(sc, spray_rate_kg_s=0.0))
               if sc.spray_rate_kg_s > 0 else None)
        for j, row in enumerate(phase_table(af, sc)):
            add(f"  phase {row['t0']:6.1f}-{row['t1']:6.1f} s: liquid {row['liquid_kg']:.2f} kg,"
                f" mass {row['mass_kg']:.2f} kg, weight {row['weight_n']:.2f} N,"
                f" hover needs {row['weight_n'] / 4:.2f} N/motor")
            for i in range(4):
                sx, sy, spin = MOTOR_LAYOUT[i]
                s = row["sigma_needed"][i]
                s_txt = "  n/a" if math.isnan(s) else f"{s:5.3f}"
                add(f"    motor {i + 1} ({'F' if sx > 0 else 'R'}{'R' if sy > 0 else 'L'}"
                    f" {'CCW' if spin > 0 else 'CW '}) max {row['fmax_n'][i]:7.2f} N"
                    f"  margin {row['margin_n'][i]:+7.2f} N  hover sigma {s_txt}"
                    f"  [{row['faults'][i]}]")
            ok = "OK" if row["balanced_margin_n"] >= 0 else "NO CONTROLLER CAN HOLD HOVER"
            add(f"    balanced max collective {row['balanced_max_n']:.2f} N vs weight"
                f" {row['weight_n']:.2f} N: margin {row['balanced_margin_n']:+.2f} N"
                f" ({100 * row['balanced_margin_n'] / row['weight_n']:+.1f} %) {ok}")
            if dry is not None:
                d = dry[j]
                add(f"    without spraying: liquid {d['liquid_kg']:.2f} kg, balanced margin"
                    f" {d['balanced_margin_n']:+.2f} N ({100 * d['balanced_margin_n'] / d['weight_n']:+.1f} %)"
                    f"{'' if d['balanced_margin_n'] >= 0 else ' NO CONTROLLER CAN HOLD HOVER'}")
            add(f"    output stage bound (yaw demand at its limit): PX4 >= 1.14 allocation {row['px4_max_n']:.2f} N"
                f" (margin {row['px4_margin_n']:+.2f} N), <= 1.13 mixer {row['mixer_max_n']:.2f} N"
                f" (margin {row['mixer_margin_n']:+.2f} N)")
            if abs(row["rp_max_n"] - row["balanced_max_n"]) > 1e-9:
                add(f"    roll/pitch-balanced only: {row['rp_max_n']:.2f} N"
                    f" (margin {row['rp_margin_n']:+.2f} N) leaves yaw torque"
                    f" {row['rp_yaw_residual_nm']:+.2f} N m unbalanced")
    return "\n".join(L) + "\n"
