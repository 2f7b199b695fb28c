"""The lockstep waits' spin-then-block policy (companion/spin_wait.py and the plant's copy) and the
companion loop reading its own socket (CompanionLink.read_sample) against a fake autopilot."""
import inspect
import threading
import time

import pytest

import companion.spin_wait as companion_spin
import sitl_plant.spin_wait as plant_spin
from companion.link import READ_LEASE_S
from companion.mav import mavlink
from test_link import pair  # noqa: F401  (the fixture: a link and a fake autopilot)

COPIES = [companion_spin, plant_spin]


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


@pytest.mark.parametrize("mod", COPIES)
def test_zero_budget_never_spins(mod):
    b = mod.SpinBudget(0.0)
    assert arms(b, 2000, lambda s: 400e-6).count(True) == 0
    assert b.begin(0.0) == 0.0 and b.waits == 2000 and b.spun_ok == 0
    with pytest.raises(ValueError):
        mod.SpinBudget(-1e-6)


@pytest.mark.parametrize("mod", COPIES)
def test_budget_follows_the_reply_latency_within_its_bounds(mod):
    b = mod.SpinBudget(500e-6)
    assert b.begin(0.0) == pytest.approx(500e-6)        # starts at the full budget
    b.end(0.0, True)
    run_waits(b, 100, 200e-6, 60e-6)                     # (within the first window: no exploring)
    assert b.begin(1.0) == pytest.approx(4 * 60e-6, rel=0.05)   # SPIN_MARGIN x the latency
    b = mod.SpinBudget(500e-6)
    run_waits(b, 100, 200e-6, 5e-6)
    assert b.begin(3.0) == pytest.approx(mod.MIN_BUDGET_S)
    b = mod.SpinBudget(500e-6)
    run_waits(b, 100, 2e-3, 1e-3, answered_spinning=True)   # capped at max_s
    assert b.begin(5.0) == pytest.approx(500e-6)


@pytest.mark.parametrize("mod", COPIES)
def test_spins_that_rarely_see_the_reply_stop_spinning(mod):
    b = mod.SpinBudget(500e-6)
    run_waits(b, mod.WINDOW, 1e-3, 900e-6, answered_spinning=False)
    assert not b.spinning and b.begin(1.0) == 0.0 and b.switches == 1


@pytest.mark.parametrize("mod", COPIES)
def test_spinning_that_slows_the_exchange_is_given_up_though_every_spin_succeeds(mod):
    # two CPU-bound jobs on the cores: spinning answers every wait but each exchange is 2.4x slower
    b = mod.SpinBudget(500e-6)
    seen = arms(b, 60 * mod.WINDOW, lambda spinning: 420e-6 if spinning else 175e-6)
    late = seen[20 * mod.WINDOW:]
    assert not b._exploit and late.count(True) <= len(late) / 16   # explores 1 window in <= 17
    assert b.explore_every > mod.FIRST_EXPLORE_EVERY                # and less and less often


@pytest.mark.parametrize("mod", COPIES)
def test_blocking_that_slows_the_exchange_gives_way_to_spinning(mod):
    b = mod.SpinBudget(500e-6)
    arms(b, 4 * mod.WINDOW, lambda spinning: 420e-6 if spinning else 175e-6)
    assert not b._exploit
    # the cores free up: blocking now costs a wake-up per exchange, spinning does not
    seen = arms(b, 40 * mod.WINDOW, lambda spinning: 120e-6 if spinning else 250e-6)
    assert b._exploit and seen[-10 * mod.WINDOW:].count(False) <= 10 * mod.WINDOW / 2


@pytest.mark.parametrize("mod", COPIES)
def test_an_arm_no_faster_than_the_margin_is_not_switched_to(mod):
    b = mod.SpinBudget(500e-6)
    arms(b, 40 * mod.WINDOW, lambda spinning: 200e-6 if spinning else 200e-6 * (1 - mod.MARGIN / 2))
    assert b._exploit and b.switches == 0


def test_the_plant_has_the_same_policy_as_the_companion():
    """Two programs, one wire: each has its own copy; they must not drift apart."""
    def body(mod):
        src = inspect.getsource(mod)
        return [line for line in src.splitlines() if "own copy" not in line and "same policy" not in line]
    if any("_mutmut_" in inspect.getsource(m) for m in (companion_spin, plant_spin)):
        pytest.skip("one copy is mutmut's instrumented source (bench/mutation.py): not comparable")
    assert body(companion_spin) == body(plant_spin)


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
    orig = link._drain

    def drain():
        n = orig()
        if n:
            calls.append(threading.current_thread())
        return n
    link._drain = drain
    b = companion_spin.SpinBudget(spin_s)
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
    s = link.read_sample(seq, 2.0, companion_spin.SpinBudget(500e-6))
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
    s = link.read_sample(0, 2.0, companion_spin.SpinBudget(500e-6))
    # after the lease lapses (no release: the loop died mid-flight) the reader thread reads again
    ap.send(ap.mav.statustext_encode(6, b"after the lease"))
    attitude_quaternion(ap, 20)
    s2 = link.wait_sample(s.seq, 10 * READ_LEASE_S + 2.0)
    assert s2 is not None and s2.t_ms == 20
    assert any(e.text == "autopilot: after the lease" for e in link.drain_events())


def test_release_reads_gives_the_socket_back_at_once(lockstep_pair, monkeypatch):
    import companion.link
    monkeypatch.setattr(companion.link, "READ_LEASE_NS", int(30e9))   # a lease that never lapses here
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
