"""How long a lockstep wait busy-polls before it blocks (pure policy: the caller passes the clock).

A blocked reader costs this 2-core VM 40-90 us per wake-up (docs/mavlink.md "Lockstep waits"),
and a lockstep tick has two of them, so polling a non-blocking socket wins while the peer has a
core of its own. It loses when it does not: a spinning process takes the core its peer (or
anything else runnable) needs, and the whole exchange slows down although every spin "succeeds"
(measured: two niced CPU-bound jobs on the 2 cores made a spinning exchange 2.4x slower than a
blocking one). So each waiter measures what it is after, the wall time per exchange (from the
end of one wait to the end of the next), and runs two arms in windows of WINDOW waits:

- the arm it exploits (spin or block), and every `explore_every` exploit windows one window of
  the other arm; the other arm is kept if its mean exchange was at least MARGIN faster than the
  exploit window just before it. Otherwise `explore_every` doubles (up to MAX_EXPLORE_EVERY:
  a machine that stays loaded pays one window in 33 of the slower arm);
- while spinning, the budget is SPIN_MARGIN x the mean recent reply latency (each capped at
  max_s), within [MIN_BUDGET_S, max_s]; a window in which fewer than MIN_SUCCESS of the waits
  were answered while spinning stops spinning at once (two flights on two cores: four
  processes, spins rarely see the reply).

In lockstep both sides see the same exchange time, so the companion's and the plant's waiters
(each its own SpinBudget) judge the same figure. max_s = 0 never spins (every wait blocks, as
before issue 7).
Both programs use it: companion/link.py (CompanionLink.read_sample) and sitl_plant/sim.py.
"""
from __future__ import annotations

WINDOW = 128                # waits per window (~0.05 s at 2-3x real time)
MARGIN = 0.05               # the explored arm must be this much faster to be kept
FIRST_EXPLORE_EVERY, MAX_EXPLORE_EVERY = 2, 32
MIN_SUCCESS = 0.5           # a spinning window with fewer waits answered while spinning: block
SPIN_MARGIN = 4.0           # spin budget = this x the mean recent reply latency
MIN_BUDGET_S = 50e-6        # never spin less than this (a shorter spin rarely sees the reply)
LATENCY_GAIN = 1.0 / 16.0   # EWMA gain of the latency mean
MAX_CYCLE_S = 0.05          # exchanges longer than this (start-up, a stalled peer) are not counted


class SpinBudget:
    """Per-waiter spin-then-block policy. Each wait: `budget = begin(now_s)`, poll for up to
    budget seconds, then block; when it ends, `end(now_s, spun_ok)` (spun_ok: the reply came
    while polling). now_s: any monotonic clock in seconds. `max_s` 0 = never spin."""

    def __init__(self, max_s: float):
        if not max_s >= 0.0:
            raise ValueError(f"spin budget must be >= 0 s, got {max_s!r}")
        self.max_s = float(max_s)
        self.spinning = self.max_s > 0.0       # the arm of this window
        self._exploit = self.spinning          # the arm believed faster
        self.explore_every = FIRST_EXPLORE_EVERY
        self.mean_s = self.max_s / SPIN_MARGIN  # reply latency EWMA: start at the full budget
        self._t_begin = 0.0
        self._t_end = None                     # end of the previous wait
        self._n = self._ok = self._cycles = 0  # this window: waits, answered spinning, timed
        self._sum = 0.0                        # this window: exchange times
        self._windows = 0                      # exploit windows since the last exploration
        # mean exchange (or None: too few timed) of the exploit window that starts an exploration;
        # set by every exploit window, read only when the exploration it starts ends
        self._prev_mean = None
        # totals for reports
        self.waits = self.spun_ok = self.switches = 0

    def begin(self, now_s: float) -> float:
        """A wait starts at now_s: how long it may poll before blocking (s)."""
        self._t_begin = now_s
        if not self.spinning:
            return 0.0
        b = SPIN_MARGIN * self.mean_s
        return self.max_s if b > self.max_s else MIN_BUDGET_S if b < MIN_BUDGET_S else b

    def end(self, now_s: float, spun_ok: bool) -> None:
        """The wait begun last ended at now_s; spun_ok: its reply came while polling."""
        self.waits += 1
        self.spun_ok += bool(spun_ok)
        if self.max_s <= 0.0:
            return
        if self.spinning:
            w = now_s - self._t_begin
            w = self.max_s if w > self.max_s else w if w >= 0.0 else self.mean_s
            self.mean_s += LATENCY_GAIN * (w - self.mean_s)
            self._ok += bool(spun_ok)
        if self._t_end is not None:
            c = now_s - self._t_end
            if 0.0 <= c < MAX_CYCLE_S:
                self._sum += c
                self._cycles += 1
        self._t_end = now_s
        self._n += 1
        if self._n >= WINDOW:
            self._end_window()

    def _end_window(self) -> None:
        mean = self._sum / self._cycles if self._cycles >= WINDOW // 2 else None
        rarely = self.spinning and self._ok < MIN_SUCCESS * self._n
        if self.spinning != self._exploit:          # an exploration window ends
            prev = self._prev_mean
            if (not rarely and mean is not None and prev is not None
                    and mean < (1.0 - MARGIN) * prev):
                self._exploit = self.spinning       # faster: keep it
                self.switches += 1
                self.explore_every = FIRST_EXPLORE_EVERY
            else:
                self.explore_every = min(2 * self.explore_every, MAX_EXPLORE_EVERY)
            self.spinning = self._exploit
            self._windows = 0
        elif rarely:                                # spins rarely see the reply: block now
            self._exploit = self.spinning = False
            self.switches += 1
            self.explore_every = FIRST_EXPLORE_EVERY
            self._windows = 0
        else:
            self._prev_mean = mean
            self._windows += 1
            if self._windows >= self.explore_every:
                self.spinning = not self._exploit   # explore the other arm for one window
                if self.spinning:
                    self.mean_s = max(self.mean_s, self.max_s / SPIN_MARGIN)
        self._n = self._ok = self._cycles = 0
        self._sum = 0.0

    def summary(self) -> str:
        """One line for end-of-run reports."""
        if self.max_s <= 0.0:
            return f"never spinning (budget 0): {self.waits} waits blocked"
        return (f"spin budget <= {self.max_s * 1e6:.0f} us: {self.spun_ok} of {self.waits} waits "
                f"answered while spinning, {self.switches} switches, now "
                f"{'spinning' if self._exploit else 'blocking'}")
