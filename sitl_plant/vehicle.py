"""The plant's physics facade (docs/architecture.md): pure, no I/O, no clock.

    vehicle = Vehicle(airframe, scenario, seed=0)
    vehicle.set_armed(True); vehicle.set_throttle([s1, s2, s3, s4]); vehicle.advance(dt)

Starts disarmed (motors off, omega_ss = 0), landed at the scenario's initial position.
Applies the scenario's fault schedule at substep boundaries (<= max_step_s late) and drains the
liquid by spraying (mass/inertia/slosh recomputed at <= 100 Hz, or at once on a > 1 % change).
Ground: airframe.ground_contact ``spring_damper`` (ground_contact.py: legs on springs, touchdown,
hard landing and tip-over recorded in ``ground_events``) or ``rigid`` (stop and level on touchdown).
ESC telemetry (esc.py) from the motor state: ``esc_sample()``.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

from .airframe import Airframe
from .dynamics import (PZ, VZ, QW, QX, QY, QZ, W1, DX, DY, DVX, DVY, QuadrotorModel,
                       VehicleState, initial_state, rest_on_ground)
from .esc import EscSample, EscTelemetry
from .faults import KINDS, FaultSet, apply_fault, validate_event
from .ground_contact import GroundContact, tilt_rad
from .motors import clean_throttle
from .scenario import Scenario, default_scenario
from .sensors import Measurement, NormalBlocks, Sensors
from .wind import Wind

LIQUID_UPDATE_PERIOD_S = 0.01     # recompute the load at most at 100 Hz ...
LIQUID_UPDATE_FRACTION = 0.01     # ... unless the mass changed by more than 1 %
TOUCHDOWN_MIN_SPEED_M_S = 0.05    # a new contact sinking slower than this is no touchdown event


class Vehicle:
    def __init__(self, airframe: Airframe, scenario: Optional[Scenario] = None, seed: int = 0):
        self.airframe = airframe
        self.scenario = scenario if scenario is not None else default_scenario()
        sc = self.scenario
        self.model = QuadrotorModel(airframe, sc.tank.offset_frd_m, (sc.tank.lx_m, sc.tank.ly_m),
                                    sc.tank.damping_ratio, sc.liquid_at(0.0))
        self._x = initial_state(sc.initial_pos_ned, math.radians(sc.initial_yaw_deg))
        self._t = 0.0
        self._liquid_t = 0.0
        self._on_ground = sc.initial_pos_ned[2] >= 0.0
        self._armed = False
        self._sigma = [0.0, 0.0, 0.0, 0.0]
        self._wss = [0.0, 0.0, 0.0, 0.0]
        self._wss_dirty = True
        self.faults = FaultSet(sc.faults)
        # sensors: the scenario's seed and the vehicle's seed together pick the stream
        self.sensors = Sensors(sc.sensors, seed=sc.sensors.seed * 1_000_003 + int(seed))
        # wind (air mass velocity seen by the aerodynamics): same seed rule, its own stream
        wc = sc.wind
        self.wind = (Wind(wc, seed=wc.seed * 1_000_003 + int(seed))
                     if wc is not None and wc.active else None)
        if self.wind is not None:
            self.model.wind_ned = self.wind.velocity_ned
        # ESC telemetry noise: its own stream, so sampling it changes no other draw
        self.esc = EscTelemetry(airframe, sc.sensors.esc,
                                NormalBlocks([sc.sensors.seed, int(seed), 2]).draw)
        self._x_prev, self._h_last = self._x, 1.0
        # ground: None = rigid (rest_on_ground); else legs on springs
        self.contact = GroundContact(airframe) if airframe.ground_contact == "spring_damper" else None
        self.ground_events: list = []     # (t, kind, sink speed m/s, tilt deg), kind in GROUND_EVENTS
        self._tipped = False
        if self.contact is not None:   # z = 0: the CG resting on the legs, loaded as at the start
            c = self.contact
            c.ground_z -= c.static_sink_m(self.model.mass, airframe.gravity_m_s2, airframe.max_step_s)
            if self._on_ground:   # the legs' force now, as at rest (damper at gravity's g h/2)
                x = list(self._x)
                x[VZ] = 0.5 * airframe.gravity_m_s2 * airframe.max_step_s
                c.apply(x, 0.0, self.model.mass, self.model.Jinv)

    # ------------------------------------------------------------------ inputs
    def set_throttle(self, sigma: Sequence[float]) -> None:
        """Four motor throttles in [0, 1] (clipped; NaN -> 0)."""
        if len(sigma) != 4:
            raise ValueError(f"set_throttle needs 4 throttles, got {len(sigma)}")
        self._sigma = [clean_throttle(s) for s in sigma]
        self._wss_dirty = True

    def set_armed(self, armed: bool) -> None:
        """Disarmed: every motor's omega_ss = 0 (off). Armed with sigma = 0: idle omega_b."""
        self._armed = bool(armed)
        self._wss_dirty = True

    def inject_fault(self, motor: int, kind: str, magnitude: Optional[float] = None,
                     offset_n: float = 0.0) -> None:
        """Apply a fault now (motor 1..4, kind in faults.KINDS; see faults.py for magnitudes)."""
        if isinstance(motor, bool) or not isinstance(motor, int) or not 1 <= motor <= 4:
            raise ValueError(f"motor must be 1..4, got {motor!r}")
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        validate_event(kind, None if magnitude is None else float(magnitude), float(offset_n),
                       f"inject_fault(motor={motor})", self.airframe.max_thrust_n)
        self._apply(motor, kind, magnitude, offset_n)

    def _apply(self, motor: int, kind: str, magnitude, offset_n) -> None:
        self._update_wss()
        af = self.airframe
        f = self.faults[motor]
        apply_fault(f, kind, magnitude, offset_n, af.motor_gain_rad_s, af.motor_idle_rad_s,
                    self._wss[motor - 1])
        self.model.loe_alpha[motor - 1] = f.loe_alpha
        self.model.loe_offset_n[motor - 1] = f.loe_offset_n
        ds = [self.faults[i].drag_scale for i in range(1, 5)]
        self.model.drag_scale = None if ds == [1.0, 1.0, 1.0, 1.0] else ds
        self.faults.history.append((self._t, motor, kind, magnitude))
        self._wss_dirty = True

    def _update_wss(self) -> None:
        if not self._wss_dirty:
            return
        af = self.airframe
        if not self._armed:
            self._wss = [0.0, 0.0, 0.0, 0.0]
        else:
            self._wss = [self.faults[i + 1].steady_speed(self._sigma[i], af.motor_gain_rad_s,
                                                          af.motor_idle_rad_s, af.omega_max_rad_s)
                         for i in range(4)]
        self._wss_dirty = False

    # ------------------------------------------------------------------ integration
    def advance(self, dt: float) -> None:
        """Integrate dt seconds with RK4 substeps of <= airframe.max_step_s."""
        if not dt > 0.0:
            if dt == 0.0:
                return
            raise ValueError(f"dt must be > 0, got {dt!r}")
        n = max(1, math.ceil(dt / self.airframe.max_step_s - 1e-9))
        h = dt / n
        t_end = self._t + dt
        model = self.model
        sc = self.scenario
        spraying = sc.spray_rate_kg_s > 0.0
        for k in range(n):
            if self.faults.next_event_time <= self._t + 1e-12:
                for ev in self.faults.due(self._t + 1e-12):
                    for m in ev.motors:
                        self._apply(m, ev.kind, ev.magnitude, ev.offset_n)
            if spraying and model.liquid_kg > 0.0:
                self._update_liquid()
            self._update_wss()
            if self.wind is not None:
                self.model.wind_ned = self.wind.step(h)
            x = self._x
            if self.contact is not None:     # the legs' impulse first, then free flight
                self._on_ground = self._contact_step(x, h)
                y = model.rk4_step(x, h, self._wss)
            else:
                resting = self._on_ground and x[PZ] >= 0.0 and model.vertical_force_n(x) >= 0.0
                y = model.rk4_step(x, h, self._wss)
                if resting:
                    rest_on_ground(y, h)
                    y[0], y[1] = x[0], x[1]
                elif y[PZ] > 0.0:              # touched down: stop on the ground, never fall through
                    rest_on_ground(y, 0.0)
                    resting = True
                self._on_ground = resting
            self._x = y
            self._t = t_end if k == n - 1 else self._t + h
        self._x_prev, self._h_last = x, h      # the last substep, for the motors' d(omega)/dt

    def _contact_step(self, x, h: float) -> bool:
        """Spring-damper ground contact over the coming step (adds the legs' impulse to x's
        velocity: at rest on the legs the impulse cancels gravity's exactly); records touchdowns,
        hard landings and a tip-over. -> landed (a leg on the ground, thrust below weight)."""
        c = self.contact
        was = c.legs_down or c.hub_down
        sink = x[VZ]
        if not (c.near(x[PZ]) and c.apply(x, h, self.model.mass, self.model.Jinv)):
            c.legs_down, c.hub_down, c.force_body = 0, False, (0.0, 0.0, 0.0)
            return False
        tilt = tilt_rad(x[QW], x[QX], x[QY], x[QZ])
        if not was and sink > TOUCHDOWN_MIN_SPEED_M_S:
            kind = "hard landing" if sink > self.airframe.hard_landing_speed_m_s else "touchdown"
            self.ground_events.append((self._t, kind, sink, math.degrees(tilt)))
        if not self._tipped and (c.hub_down or tilt > c.tip_angle_rad):
            self._tipped = True
            self.ground_events.append((self._t, "tip-over", sink, math.degrees(tilt)))
        return c.legs_down > 0 and self.model.vertical_force_n(x) >= 0.0

    def _update_liquid(self) -> None:
        target = self.scenario.liquid_at(self._t)
        cur = self.model.liquid_kg
        if (self._t - self._liquid_t >= LIQUID_UPDATE_PERIOD_S
                or abs(target - cur) > LIQUID_UPDATE_FRACTION * max(cur, 1e-9) or target == 0.0):
            if target != cur:
                self.model.set_liquid(target)
            self._liquid_t = self._t

    # ------------------------------------------------------------------ outputs
    @property
    def t(self) -> float:
        return self._t

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def throttle(self) -> tuple:
        return tuple(self._sigma)

    @property
    def landed(self) -> bool:
        """On the ground and not climbing."""
        return self._on_ground

    @property
    def height_above_ground_m(self) -> float:
        """Vertical distance from the feet of a level vehicle to the ground, >= 0 (m): what a
        downward distance sensor, tilt-corrected as PX4's dist_bottom is, reads (0 standing)."""
        pz = self._x[PZ]
        if self.contact is None:
            return max(0.0, -pz)
        c = self.contact
        return max(0.0, c.ground_z - self.airframe.landing_gear_height_m - pz)

    @property
    def liquid_mass(self) -> float:
        """Liquid aboard (kg), as used by the physics."""
        return self.model.liquid_kg

    @property
    def total_mass(self) -> float:
        return self.model.mass

    @property
    def thrusts_n(self) -> tuple:
        """Each motor's thrust now (N, faults applied)."""
        x = self._x
        return self.model.motor_thrusts(x[W1], x[W1 + 1], x[W1 + 2], x[W1 + 3])

    @property
    def steady_speeds_rad_s(self) -> tuple:
        """Each motor's commanded steady speed omega_ss (rad/s, faults applied)."""
        self._update_wss()
        return tuple(self._wss)

    @property
    def tipped_over(self) -> bool:
        """The vehicle tipped over on the ground (spring_damper contact only)."""
        return self._tipped

    def esc_sample(self) -> EscSample:
        """ESC telemetry now (esc.py): speeds, d(omega)/dt over the last substep, drag scales."""
        x, xp, h = self._x, self._x_prev, self._h_last
        w = (x[W1], x[W1 + 1], x[W1 + 2], x[W1 + 3])
        dw = tuple((a - b) / h for a, b in zip(w, xp[W1:W1 + 4]))
        ds = tuple(self.faults[i].drag_scale for i in range(1, 5))
        return self.esc.sample(w, dw, ds, self._armed)

    def _specific_force(self) -> tuple:
        x = self._x
        if self.contact is not None:   # thrust plus the legs' push, over the mass
            self._update_wss()
            self.model.derivative(x, self._wss)
            ax, ay, az = self.model.last_specific_force
            fx, fy, fz = self.contact.force_body
            m = self.model.mass
            return (ax + fx / m, ay + fy / m, az + fz / m)
        if self._on_ground:   # the ground carries the weight: accelerometer reads -g (world up)
            qw, qx, qy, qz = x[QW], x[QX], x[QY], x[QZ]
            g = self.airframe.gravity_m_s2
            return (-g * 2.0 * (qx * qz - qw * qy), -g * 2.0 * (qy * qz + qw * qx),
                    -g * (1.0 - 2.0 * (qx * qx + qy * qy)))
        self._update_wss()
        self.model.derivative(x, self._wss)
        return self.model.last_specific_force

    @property
    def state(self) -> VehicleState:
        x = self._x
        return VehicleState(self._t, tuple(x[0:3]), tuple(x[3:6]), tuple(x[6:10]),
                            tuple(x[10:13]), tuple(x[13:17]), (x[DX], x[DY], x[DVX], x[DVY]),
                            tuple(self._specific_force()))

    def measure(self) -> Measurement:
        return self.sensors.measure(self.state)
