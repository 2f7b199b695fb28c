"""The lockstep waits' spin-then-block policy (mavwire/spin_wait.py, both programs' one policy) and the
companion loop reading its own socket (CompanionLink.read_sample) against a fake autopilot."""
import math
import threading
import time

import pytest

from mavwire import spin_wait
from companion.link import READ_LEASE_S
from companion.mav import mavlink
from test_link import pair  # noqa: F401  (the fixture: a link and a fake autopilot)


def run_waits(b, n, exchange_s, latency_s, answered_spinning=None, t=0.0):
    """n waits, each exchange_s apart (end to end), each answered after latency_s; the reply
    came while spinning iff it came within the budget (or answered_spinning says)."""
    for _ in range(n):
        budget = b.begin(t)
        ok = latency_s <= budget if answered_spinning is None else answered_spinning
        t += exchange_s
        b.end(t - exchange_s + latency_s if latency_s < exchange_s else t, ok)
    return t


def arms(b, n, exchange_of, latency_s=100e-6):
    """n waits; exchange_of(spinning) = the exchange time of the arm in use. -> the arms seen."""
    seen, t = [], 0.0
    for _ in range(n):
        spinning = b.spinning
        budget = b.begin(t)
        seen.append(spinning)
        t += exchange_of(spinning)
        b.end(t, spinning and latency_s <= budget)
    return seen


def test_zero_budget_never_spins():
    b = spin_wait.SpinBudget(0.0)
    assert arms(b, 2000, lambda s: 400e-6).count(True) == 0
    assert b.begin(0.0) == 0.0 and b.waits == 2000 and b.spun_ok == 0
    with pytest.raises(ValueError):
        spin_wait.SpinBudget(-1e-6)


def test_budget_follows_the_reply_latency_within_its_bounds():
    b = spin_wait.SpinBudget(500e-6)
    assert b.begin(0.0) == pytest.approx(500e-6)        # starts at the full budget
    b.end(0.0, True)
    run_waits(b, 100, 200e-6, 60e-6)                     # (within the first window: no exploring)
    assert b.begin(1.0) == pytest.approx(4 * 60e-6, rel=0.05)   # SPIN_MARGIN x the latency
    b = spin_wait.SpinBudget(500e-6)
    run_waits(b, 100, 200e-6, 5e-6)
    assert b.begin(3.0) == pytest.approx(spin_wait.MIN_BUDGET_S)
    b = spin_wait.SpinBudget(500e-6)
    run_waits(b, 100, 2e-3, 1e-3, answered_spinning=True)   # capped at max_s
    assert b.begin(5.0) == pytest.approx(500e-6)


def test_spins_that_rarely_see_the_reply_stop_spinning():
    b = spin_wait.SpinBudget(500e-6)
    run_waits(b, spin_wait.WINDOW, 1e-3, 900e-6, answered_spinning=False)
    assert not b.spinning and b.begin(1.0) == 0.0 and b.switches == 1


def test_spinning_that_slows_the_exchange_is_given_up_though_every_spin_succeeds():
    # two CPU-bound jobs on the cores: spinning answers every wait but each exchange is 2.4x slower
    b = spin_wait.SpinBudget(500e-6)
    seen = arms(b, 60 * spin_wait.WINDOW, lambda spinning: 420e-6 if spinning else 175e-6)
    late = seen[20 * spin_wait.WINDOW:]
    assert not b._exploit and late.count(True) <= len(late) / 16   # explores 1 window in <= 17
    assert b.explore_every > spin_wait.FIRST_EXPLORE_EVERY                # and less and less often


def test_blocking_that_slows_the_exchange_gives_way_to_spinning():
    b = spin_wait.SpinBudget(500e-6)
    arms(b, 4 * spin_wait.WINDOW, lambda spinning: 420e-6 if spinning else 175e-6)
    assert not b._exploit
    # the cores free up: blocking now costs a wake-up per exchange, spinning does not
    seen = arms(b, 40 * spin_wait.WINDOW, lambda spinning: 120e-6 if spinning else 250e-6)
    assert b._exploit and seen[-10 * spin_wait.WINDOW:].count(False) <= 10 * spin_wait.WINDOW / 2


def test_an_arm_no_faster_than_the_margin_is_not_switched_to():
    b = spin_wait.SpinBudget(500e-6)
    arms(b, 40 * spin_wait.WINDOW, lambda spinning: 200e-6 if spinning else 200e-6 * (1 - spin_wait.MARGIN / 2))
    assert b._exploit and b.switches == 0


# ----------------------------------------------------------------- the loop reading its own socket
def attitude_quaternion(ap, t_ms):
    ap.send(ap.mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03))


@pytest.fixture
def lockstep_pair(pair):
    link, ap = pair
    link.sample_msg_id = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    return link, ap


@pytest.mark.parametrize("spin_s", [0.0, 500e-6])
def test_read_sample_dispatches_in_the_callers_thread_and_the_reader_thread_parks(lockstep_pair, spin_s):
    link, ap = lockstep_pair
    reader = next(th for th in link._threads if th.name == "mav-reader")
    calls = []
    orig = link._connection.drain

    def drain():
        n = orig()
        if n:
            calls.append(threading.current_thread())
        return n
    link._connection.drain = drain
    b = spin_wait.SpinBudget(spin_s)
    seq, since = 0, None
    for k in range(1, 60):
        attitude_quaternion(ap, 10 * k)
        s = link.read_sample(seq, 2.0, b)
        assert s is not None and s.t_ms == 10 * k
        seq = s.seq
        if since is None:
            since = len(calls)
        time.sleep(0.001)     # the datagram waits for us in the socket: whoever reads first gets it
    assert b.waits == 59 and link.counters["samples"] == 59
    # once read_sample has run, only this thread reads the socket while its lease lasts
    assert reader not in calls[since:] and len(calls) >= 58


def test_acks_statustext_and_mode_events_are_handled_while_the_loop_reads(lockstep_pair):
    link, ap = lockstep_pair
    link.drain_events()
    result = {}
    cmd = threading.Thread(target=lambda: result.setdefault("r", link.set_mode_offboard(1.0, 0)))
    cmd.start()
    seq = 0
    ap.receive("COMMAND_LONG")
    ap.send(ap.mav.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 1, 191))
    ap.send(ap.mav.statustext_encode(4, b"hello from the autopilot"))
    ap.heartbeat(custom_mode=6 << 16, armed=True)
    attitude_quaternion(ap, 20)
    s = link.read_sample(seq, 2.0, spin_wait.SpinBudget(500e-6))
    cmd.join(2.0)
    assert s.t_ms == 20 and s.armed and s.offboard
    assert result["r"] == mavlink.MAV_RESULT_ACCEPTED
    texts = [e.text for e in link.drain_events()]
    assert "autopilot: hello from the autopilot" in texts and "armed" in texts
    # validation and its counters are the same code: a NaN quaternion is refused
    ap.send(ap.mav.attitude_quaternion_encode(30, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert link.read_sample(s.seq, 0.05, None) is None
    assert link.rejected["quaternion"] == 1


def test_the_reader_thread_takes_the_socket_back_when_the_loop_stops_reading(lockstep_pair):
    link, ap = lockstep_pair
    attitude_quaternion(ap, 10)
    s = link.read_sample(0, 2.0, spin_wait.SpinBudget(500e-6))
    # after the lease lapses (no release: the loop died mid-flight) the reader thread reads again
    ap.send(ap.mav.statustext_encode(6, b"after the lease"))
    attitude_quaternion(ap, 20)
    s2 = link.wait_sample(s.seq, 10 * READ_LEASE_S + 2.0)
    assert s2 is not None and s2.t_ms == 20
    assert any(e.text == "autopilot: after the lease" for e in link.drain_events())


def test_release_reads_gives_the_socket_back_at_once(lockstep_pair, monkeypatch):
    import companion.link_connection
    monkeypatch.setattr(companion.link_connection, "READ_LEASE_NS", int(30e9))   # a lease that never lapses here
    link, ap = lockstep_pair
    attitude_quaternion(ap, 30)
    assert link.read_sample(0, 2.0, None).t_ms == 30
    link.release_reads()      # a command's ACK arrives with nobody in read_sample
    result = {}
    cmd = threading.Thread(target=lambda: result.setdefault("r", link.arm(True, timeout_s=0.3, retries=0)))
    cmd.start()
    ap.receive("COMMAND_LONG")
    ap.send(ap.mav.command_ack_encode(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 1, 191))
    cmd.join(2.0)
    assert result["r"] == mavlink.MAV_RESULT_ACCEPTED


class _BothWaits:
    def __init__(self):
        self.calls = []

    def wait_sample(self, after_seq, timeout_s):
        self.calls.append("hand-over")

    def read_sample(self, after_seq, timeout_s, spin):
        self.calls.append(("own", spin.max_s))

    def release_reads(self):
        self.calls.append("release")


def test_lockstep_pacer_reads_its_own_socket_only_with_a_spin_budget():
    from companion.loop import LockstepPacer
    link = _BothWaits()
    LockstepPacer(link, 0.1).wait(0)                 # the default (0): the reader's hand-over
    LockstepPacer(link, 0.1, 0.0).wait(0)
    pacer = LockstepPacer(link, 0.1, 500e-6)
    pacer.wait(0)
    pacer.done()
    assert link.calls == ["hand-over", "hand-over", ("own", 500e-6), "release"]


# ------------------------------------------ the adaptive policy, number by number (injected clock)
# Exchange times are multiples of 2^-24 s and every clock value a sum of them, so the window means
# below are exact binary fractions: E = 2^-12 s = 244.140625 us.
E = 2.0 ** -12
STALL = 2.0 ** -4          # 62.5 ms: longer than MAX_CYCLE_S, not timed


def window(b, t, exchanges, latency_s=None, ok=None):
    """One wait per exchange time in `exchanges` (a float: WINDOW of them), from clock t: each wait
    begins latency_s before its exchange ends (default: when the previous one ended), ends at the
    end of its exchange; ok (default: the arm is spinning) says the reply came while polling.
    -> (the clock at the end, the arm of the window)."""
    if isinstance(exchanges, float):
        exchanges = [exchanges] * spin_wait.WINDOW
    arm = b.spinning
    for c in exchanges:
        b.begin(t if latency_s is None else t + c - latency_s)
        t += c
        b.end(t, arm if ok is None else ok)
        assert b.spinning == arm or b._n == 0          # the arm changes only between windows
    return t, arm


def windows(b, t, n, spin_exchange, block_exchange, **kw):
    """n windows, each arm at its own exchange time. -> (clock, [arm of each window])."""
    seen = []
    for _ in range(n):
        t, arm = window(b, t, spin_exchange if b.spinning else block_exchange, **kw)
        seen.append(arm)
    return t, seen


def test_a_new_budget_and_its_argument_check():
    b = spin_wait.SpinBudget(1e-3)
    assert (b.max_s, b.spinning, b._exploit, b.explore_every) == (1e-3, True, True, 2)
    assert b.mean_s == 250e-6 and b.begin(0.0) == pytest.approx(1e-3, rel=1e-12)  # 4 x 250 us
    assert (b.waits, b.spun_ok, b.switches, b._n, b._ok, b._cycles, b._sum) == (0, 0, 0, 0, 0, 0, 0.0)
    z = spin_wait.SpinBudget(0)
    assert z.max_s == 0.0 and type(z.max_s) is float and not z.spinning and not z._exploit
    for bad, shown in ((-1e-6, "-1e-06"), (math.nan, "nan")):
        with pytest.raises(ValueError, match=rf"^spin budget must be >= 0 s, got {shown}$"):
            spin_wait.SpinBudget(bad)


def test_each_wait_moves_the_latency_mean_and_the_window_counters():
    b = spin_wait.SpinBudget(1e-3)
    m = 250e-6
    b.begin(0.5)
    b.end(0.5 + E, True)                     # latency E: m += (E - m) / 16
    m += (E - m) / 16
    assert b.mean_s == pytest.approx(m, rel=1e-12)
    assert b.begin(0.5 + 2 * E) == pytest.approx(4 * m, rel=1e-12)     # 998.5 us: under max_s
    assert (b._n, b._ok, b._cycles, b._sum, b.waits, b.spun_ok) == (1, 1, 0, 0.0, 1, 1)  # no cycle yet
    b.end(0.5 + 6 * E, False)                # latency 4 E = 977 us, not answered while spinning
    m += (4 * E - m) / 16
    assert b.mean_s == pytest.approx(m, rel=1e-12)
    assert (b._n, b._ok, b._cycles, b._sum, b.waits, b.spun_ok) == (2, 1, 1, 5 * E, 2, 1)
    b.begin(0.5 + 6 * E)
    b.end(0.5 + 14 * E, True)                # latency 8 E = 1.95 ms > max_s: counted as max_s
    m += (1e-3 - m) / 16
    assert b.mean_s == pytest.approx(m, rel=1e-12)
    assert (b._n, b._ok, b._cycles, b._sum, b.waits, b.spun_ok) == (3, 2, 2, 13 * E, 3, 2)
    assert 4 * m > 1e-3 and b.begin(1.0) == 1e-3                        # capped at max_s
    for _ in range(200):                     # replies after 5 us: the floor MIN_BUDGET_S
        b.begin(1.0)
        b.end(1.0 + 5e-6, True)
    assert 4 * b.mean_s < spin_wait.MIN_BUDGET_S and b.begin(2.0) == 50e-6


def test_latency_clamps_and_which_exchanges_are_timed():
    b = spin_wait.SpinBudget(1e-3)
    b.begin(0.0)
    b.end(0.0, True)                         # latency 0: m = 250 us x 15/16
    assert b.mean_s == pytest.approx(250e-6 * 15 / 16, rel=1e-12)
    assert b._cycles == 0
    b.begin(0.0)
    b.end(0.0, True)                         # an exchange of 0 s is timed (0 <= c)
    assert (b._cycles, b._sum) == (1, 0.0)
    m = b.mean_s
    b.begin(0.125)
    b.end(0.0625, True)                      # the clock behind the wait's begin: latency not counted;
    assert b.mean_s == m                     # the exchange 0.0625 s >= MAX_CYCLE_S: not timed
    assert (b._cycles, b._sum, b._n) == (1, 0.0, 3)
    b.begin(0.0625)
    b.end(0.0625 + 0.05, True)               # exactly MAX_CYCLE_S: not timed
    assert (b._cycles, b._sum) == (1, 0.0)
    b.begin(0.1125)
    b.end(0.1125 + E, True)
    assert (b._cycles, b._sum) == (2, pytest.approx(E, rel=1e-12))
    b.begin(0.1)
    b.end(0.1, True)                         # before the previous end: negative, not timed
    assert (b._cycles, b._n, b.waits) == (2, 6, 6)


def test_a_window_is_WINDOW_waits_and_keeps_its_mean_exchange():
    b = spin_wait.SpinBudget(500e-6)
    t, _ = window(b, 0.0, [E] * (spin_wait.WINDOW - 1))
    assert (b._n, b._ok, b._cycles) == (127, 127, 126) and b._sum == 126 * E
    assert b._prev_mean is None and b._windows == 0
    t, _ = window(b, t, [2 * E])             # the 128th wait ends the window
    assert (b._n, b._ok, b._cycles, b._sum) == (0, 0, 0, 0.0)
    assert b._prev_mean == (126 * E + 2 * E) / 127 and b._windows == 1     # 127 timed exchanges
    t, _ = window(b, t, [E] * 64 + [STALL] * 64)   # 64 timed ones are enough for a mean ...
    assert b._prev_mean == E and b._windows == 2 and not b.spinning   # (2nd window: explore)
    b = spin_wait.SpinBudget(500e-6)
    t, _ = window(b, 0.0, E)
    window(b, t, [E] * 63 + [STALL] * 65)   # ... 63 are not
    assert b._prev_mean is None


def test_equal_arms_explore_less_and_less_often_up_to_one_window_in_33():
    b = spin_wait.SpinBudget(500e-6)
    t, seen = 0.0, []
    every = []
    for _ in range(6):
        t, s = windows(b, t, b.explore_every + 1, E, E)
        seen += s
        every.append(b.explore_every)
    assert every == [4, 8, 16, 32, 32, 32]
    expected = []
    for n in (2, 4, 8, 16, 32, 32):
        expected += [True] * n + [False]
    assert seen == expected and b._exploit and b.switches == 0


def test_a_faster_explored_arm_is_kept_and_exploration_starts_over():
    b = spin_wait.SpinBudget(500e-6)
    # spinning: exchanges E, replies after E/4 = 61 us; blocking: exchanges E/2
    t, seen = windows(b, 0.0, 3, E, E / 2, latency_s=E / 4)
    assert seen == [True, True, False]
    assert not b._exploit and not b.spinning and b.switches == 1 and b.explore_every == 2
    assert b.mean_s < 70e-6                          # the latency mean followed the 61 us replies
    t, seen = windows(b, t, 2, E, E / 2, latency_s=E / 4)
    assert seen == [False, False] and b.spinning     # two exploit windows, then spinning is explored
    assert b.mean_s == 125e-6 and b.begin(t) == 500e-6   # from the full budget again (max_s / 4)
    t, seen = windows(b, t, 1 + 4 + 1, E, E / 2, latency_s=E / 4)
    assert seen == [True, False, False, False, False, True] and b.explore_every == 8   # 2 failed
    assert b.summary() == ("spin budget <= 500 us: 512 of 1408 waits answered while spinning, "
                           "1 switches, now blocking")
    # the cores free up: spinning's exchange E/4 beats blocking's E/2 at the next exploration
    t, seen = windows(b, t, 8 + 1, E / 4, E / 2, latency_s=E / 8)
    assert seen == [False] * 8 + [True] and b._exploit and b.switches == 2 and b.explore_every == 2


def test_exploring_blocking_keeps_the_spin_latency_mean():
    b = spin_wait.SpinBudget(500e-6)
    t, seen = windows(b, 0.0, 3, E, E, latency_s=E / 4)
    assert seen == [True, True, False] and b.spinning
    m = b.mean_s
    assert m < 70e-6 and b.begin(t) == pytest.approx(4 * m, rel=1e-12)   # not reset to max_s / 4


@pytest.mark.parametrize("ratio, kept", [(3850 / 4096, True), (3933 / 4096, False)])
def test_the_explored_arm_must_be_MARGIN_faster(ratio, kept):
    # 0.940 x and 0.960 x the exploit window's mean exchange: 5 % is the line
    b = spin_wait.SpinBudget(500e-6)
    _, seen = windows(b, 0.0, 3, E, E * ratio)
    assert seen == [True, True, False]
    assert b._exploit is not kept and b.switches == int(kept)
    assert b.explore_every == (2 if kept else 4)


def test_window_means_count_only_timed_exchanges():
    b = spin_wait.SpinBudget(500e-6)
    t, _ = window(b, 0.0, E)
    # half the spinning exchanges stalled: its mean is still E (not E / 2) ...
    t, _ = window(b, t, [E, STALL] * 64)
    assert b._prev_mean == E and not b.spinning
    # ... so blocking at 0.75 E is faster by more than the margin
    window(b, t, 0.75 * E)
    assert not b._exploit and b.switches == 1


@pytest.mark.parametrize("timed, kept", [(64, True), (63, False)])
def test_an_exploration_needs_half_a_window_of_timed_exchanges(timed, kept):
    b = spin_wait.SpinBudget(500e-6)
    t, _ = windows(b, 0.0, 2, E, E)
    t, arm = window(b, t, [E / 2] * timed + [STALL] * (spin_wait.WINDOW - timed))
    assert arm is False and b._exploit is not kept and b.explore_every == (2 if kept else 4)


def test_an_exploration_after_a_stalled_exploit_window_is_not_judged():
    b = spin_wait.SpinBudget(500e-6)
    t, _ = window(b, 0.0, E)
    t, _ = window(b, t, [STALL] * spin_wait.WINDOW)       # no mean for the window before exploring
    assert b._prev_mean is None and not b.spinning
    window(b, t, E / 4)                             # blocking 4x faster, but nothing to compare with
    assert b._exploit and b.switches == 0 and b.explore_every == 4


@pytest.mark.parametrize("answered, blocks", [(64, False), (63, True)])
def test_spinning_stops_when_fewer_than_half_the_waits_are_answered(answered, blocks):
    b = spin_wait.SpinBudget(500e-6)
    t = 0.0
    for k in range(spin_wait.WINDOW):
        b.begin(t)
        t += E
        b.end(t, k < answered)
    assert b.spinning is not blocks and b._exploit is not blocks and b.switches == int(blocks)
    assert b.spun_ok == answered and b.waits == spin_wait.WINDOW


def test_giving_up_spinning_restarts_the_exploration_count():
    b = spin_wait.SpinBudget(500e-6)
    t, seen = windows(b, 0.0, 4, E, E)          # spin, spin, explore blocking (no faster), spin
    assert seen == [True, True, False, True] and b.explore_every == 4 and b._windows == 1
    t, arm = window(b, t, E, ok=False)          # no spin answered: block now
    assert arm and not b.spinning and b.switches == 1 and b.explore_every == 2 and b._windows == 0
    # blocking windows are never "rarely answered": two of them, then spinning is explored
    t, seen = windows(b, t, 3, E, E)
    assert seen == [False, False, True] and b.switches == 1


def test_every_give_up_and_every_switch_back_is_counted():
    b = spin_wait.SpinBudget(500e-6)
    t = 0.0
    for k in range(3):
        t, arm = window(b, t, E, ok=False)          # no spin answered: block now
        assert arm and not b._exploit and b.switches == 2 * k + 1
        t, seen = windows(b, t, 3, E / 4, E)        # two blocking windows, then spinning explored:
        assert seen == [False, False, True] and b._exploit and b.switches == 2 * k + 2   # 4x faster
    assert b.summary().endswith(": 384 of 1536 waits answered while spinning, 6 switches, now spinning")


def test_an_explored_spin_that_rarely_sees_the_reply_is_not_kept():
    b = spin_wait.SpinBudget(500e-6)
    t, _ = window(b, 0.0, E, ok=False)          # -> blocking
    t, seen = windows(b, t, 2, E, E)
    assert seen == [False, False] and b.spinning
    window(b, t, E / 4, ok=False)               # 4x faster, but no spin answered
    assert not b._exploit and not b.spinning and b.switches == 1 and b.explore_every == 4


def test_summary_lines():
    z = spin_wait.SpinBudget(0.0)
    for k in range(3):
        assert z.begin(k) == 0.0
        z.end(k + 0.5, k == 0)
    assert z.summary() == "never spinning (budget 0): 3 waits blocked"
    assert (z.waits, z.spun_ok) == (3, 1)
    b = spin_wait.SpinBudget(250.4999e-6)            # in whole us, rounded: 250
    assert b.summary() == ("spin budget <= 250 us: 0 of 0 waits answered while spinning, "
                           "0 switches, now spinning")
    t, _ = windows(b, 0.0, 2, E, E)
    assert not b.spinning                        # exploring: the report names the exploited arm
    assert b.summary() == ("spin budget <= 250 us: 256 of 256 waits answered while spinning, "
                           "0 switches, now spinning")
