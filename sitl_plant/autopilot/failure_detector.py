"""Motor failure detection from ESC telemetry, as PX4's commander does it
(src/modules/commander/failure_detector/FailureDetector.cpp, updateMotorStatus; FD_ACT_* parameters).

Per motor i, while armed:
- telemetry timeout: a motor whose ESC once reported a current > 0 and whose last report is older
  than 100 ms is flagged while the timeout lasts;
- undercurrent: motor command u_i (the allocator's actuator setpoint, 0..1) > FD_ACT_MOT_THR and
  current < u_i * FD_ACT_MOT_C2T for longer than FD_ACT_MOT_TOUT -> flagged, never cleared in flight.
Disarming clears the undercurrent state. The mask (bit i = motor i+1) is what CA_FAILURE_MODE reads.
Pure: the caller passes simulated time and each ESC report (time s, current A) or None (no report).
"""
from __future__ import annotations

TELEMETRY_TIMEOUT_S = 0.1   # FailureDetector.cpp: esc_timed_out = telemetry_age > 100_ms


class MotorFailureDetector:
    def __init__(self, n_motors: int = 4, throttle_threshold: float = 0.2, current_per_throttle_a: float = 2.0,
                 time_threshold_s: float = 0.1):
        self.n = n_motors
        self.thr, self.c2t, self.tout = throttle_threshold, current_per_throttle_a, time_threshold_s
        self.valid_mask = 0          # ESC reported a current > 0 at some point
        self.timed_out_mask = 0
        self.undercurrent_mask = 0
        self._under_since = [None] * n_motors

    @property
    def motor_failure_mask(self) -> int:
        return self.timed_out_mask | self.undercurrent_mask

    def update(self, t: float, armed: bool, commands, reports) -> int:
        """commands: motor commands 0..1; reports: per motor (t_report s, current A) or None."""
        if not armed:
            self._under_since = [None] * self.n
            self.undercurrent_mask = 0
            return self.motor_failure_mask
        for i in range(self.n):
            rep = reports[i]
            if rep is None:
                continue
            t_rep, current = rep
            bit = 1 << i
            if current > 0.0:
                self.valid_mask |= bit
            timed_out = t - t_rep > TELEMETRY_TIMEOUT_S
            if self.valid_mask & bit and timed_out:
                self.timed_out_mask |= bit
            elif not timed_out:
                self.timed_out_mask &= ~bit
            u = commands[i]
            u = abs(u) if u == u else 0.0
            if u > self.thr and current < u * self.c2t and not timed_out:
                if self._under_since[i] is None:
                    self._under_since[i] = t
            else:
                self._under_since[i] = None
            if self._under_since[i] is not None and t - self._under_since[i] > self.tout:
                self.undercurrent_mask |= bit
        return self.motor_failure_mask
