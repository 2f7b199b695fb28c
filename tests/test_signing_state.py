"""The signing state that survives a restart (mavwire/signing_state.py): restore's numbers by
hand, the file's round trip and its refusals, the guard restored from it (a replayed packet
refused, the genuine sender not locked out), the saver's bounded rate and clean final save."""
import dataclasses
import json
import os
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from companion.mav import mavlink  # noqa: E402  (MAVLink 2 first)
from mavwire import signing as S  # noqa: E402
from mavwire.signing_state import (MARGIN, MAX_KEYS, SavedSigning, SigningStateError,  # noqa: E402
                                   SigningStateFile, StateSaver, decode, encode,
                                   key_fingerprint, restore)

KEY = bytes(range(1, 33))
OTHER = bytes(range(2, 34))


def test_restore_starts_past_the_saved_timestamp_and_refuses_what_each_stream_sent():
    # stream A sent at 990_000 (accepted when we were at 995_000); B idle since 400_000
    saved = SavedSigning(1_000_000, {(0, 1, 191): (990_000, 995_000), (1, 255, 190): (400, 400_000)},
                         clean=True)
    # the clock behind the saved value (a restart 0.7 s later, or a clock that went back)
    ts, floors = restore(saved, now=1_000_000 + 70_000)
    assert ts == 1_000_000 + MARGIN == 1_100_000
    assert floors == {(0, 1, 191): (990_000, 995_000), (1, 255, 190): (400, 400_000)}  # exact
    assert restore(saved, now=5_000_000)[0] == 5_000_000                 # the clock ahead: the clock
    # a periodic save (no clean exit): where each sender's clock could be at the crash, at most
    # a save period after the save: + its idle time at the save + the margin
    _, floors = restore(dataclasses.replace(saved, clean=False), 0)
    assert floors == {(0, 1, 191): (990_000 + 5_000 + MARGIN, 1_000_000 + MARGIN),
                      (1, 255, 190): (400 + 600_000 + MARGIN, 1_000_000 + MARGIN)}
    assert restore(None, now=123) == (123, {})                           # first start


def test_the_file_round_trips_and_names_keys_by_fingerprint_only(tmp_path):
    f = SigningStateFile(tmp_path / "state.json")
    assert f.load(key_fingerprint(KEY)) is None                           # no file yet: first start
    a = SavedSigning(7, {(0, 1, 191): (5, 6), (2, 3, 4): (6, 7)}, clean=False)
    b = SavedSigning(9, {}, clean=True)
    f.save(key_fingerprint(KEY), a)
    f.save(key_fingerprint(OTHER), b)
    assert f.load(key_fingerprint(KEY)) == a and f.load(key_fingerprint(OTHER)) == b
    raw = (tmp_path / "state.json").read_bytes()
    assert KEY.hex().encode() not in raw and KEY not in raw and KEY.hex()[:16].encode() not in raw
    assert (tmp_path / "state.json").stat().st_mode & 0o777 == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["state.json"]        # no temporary left
    assert key_fingerprint(KEY) != key_fingerprint(OTHER) and len(key_fingerprint(KEY)) == 16


def test_a_file_keeps_the_most_recent_keys_only(tmp_path):
    f = SigningStateFile(tmp_path / "s.json")
    keys = [bytes([k + 1]) * 32 for k in range(MAX_KEYS + 3)]
    for k in keys:
        f.save(key_fingerprint(k), SavedSigning(1, {}, True))
    f.save(key_fingerprint(keys[3]), SavedSigning(2, {}, True))          # used again: kept
    assert f.load(key_fingerprint(keys[0])) is None
    assert f.load(key_fingerprint(keys[3])).timestamp == 2
    assert f.load(key_fingerprint(keys[-1])) is not None


GOOD = json.loads(encode({"0123456789abcdef": SavedSigning(5, {(0, 1, 1): (4, 5)}, True)}))


@pytest.mark.parametrize("text, problem", [
    ("{", "not JSON"),
    ("[]", "not a mavlink-signing-state file"),
    (json.dumps({**GOOD, "version": 2}), "version 2, expected 1"),
    (json.dumps({**GOOD, "keys": {"ABC": {}}}), "16 lower-case hex digits"),
    (json.dumps({**GOOD, "keys": {"0123456789abcdef": {"timestamp": -1, "clean": True,
                                                       "streams": []}}}), "timestamp must be"),
    (json.dumps({**GOOD, "keys": {"0123456789abcdef": {"timestamp": 1, "clean": True,
                                                       "streams": [[0, 256, 1, 5, 5]]}}}), "ids must be"),
    (json.dumps({**GOOD, "keys": {"0123456789abcdef": {"timestamp": 1, "clean": True,
                                                       "streams": [[0, 1, 1, 5]]}}}), "a stream is"),
    (json.dumps({**GOOD, "keys": {"0123456789abcdef": {"timestamp": 1, "clean": "yes",
                                                       "streams": []}}}), "expected timestamp, clean"),
    (json.dumps({**GOOD, "keys": {"0123456789abcdef": {"timestamp": 2 ** 48, "clean": True,
                                                       "streams": []}}}), "timestamp must be"),
])
def test_a_hostile_file_is_refused_naming_the_problem(tmp_path, text, problem):
    with pytest.raises(SigningStateError, match=problem):
        decode(text)
    p = tmp_path / "s.json"
    p.write_text(text)
    with pytest.raises(SigningStateError, match=f"signing state {p}: .*delete it"):
        SigningStateFile(p).load(key_fingerprint(KEY))


def _sender(key=KEY, comp=191):
    m = mavlink.MAVLink(None, 1, comp)
    S.enable(m, key)
    return m


def _receiver():
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    return rx, S.enable(rx, KEY)


def _arm(m) -> bytes:
    return m.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0).pack(m)


def test_a_restored_guard_refuses_a_packet_it_had_accepted_and_takes_the_next_genuine_one():
    companion = _sender()
    rx, guard = _receiver()
    captured = _arm(companion)
    assert [m.get_type() for m in rx.parse_buffer(captured)] == ["COMMAND_LONG"]
    saved = guard.snapshot(clean=True)
    # without the state a restarted receiver obeys the capture again (the issue's finding)
    fresh, fresh_guard = _receiver()
    assert [m.get_type() for m in fresh.parse_buffer(captured)] == ["COMMAND_LONG"]
    # restored from the state: refused and counted as a replay
    again, again_guard = _receiver()
    again_guard.restore(saved)
    assert again.parse_buffer(captured) in ([], None) and again_guard.rejected["replay"] == 1
    assert [m.get_type() for m in again.parse_buffer(_arm(companion))] == ["COMMAND_LONG"]
    # our own timestamp starts a save period past the saved one: never reused
    assert again.signing.timestamp >= saved.timestamp + MARGIN


def test_after_a_crash_a_packet_accepted_since_the_last_periodic_save_is_refused():
    companion = _sender()
    rx, guard = _receiver()
    rx.parse_buffer(_arm(companion))
    periodic = guard.snapshot(clean=False)               # the last save before the crash
    late = _arm(companion)                               # accepted after the save, then the crash
    assert [m.get_type() for m in rx.parse_buffer(late)] == ["COMMAND_LONG"]
    again, again_guard = _receiver()
    again_guard.restore(periodic)
    assert again.parse_buffer(late) in ([], None) and again_guard.rejected["replay"] == 1
    # a clean save instead would not cover it: that is what the margin is for
    clean, clean_guard = _receiver()
    clean_guard.restore(dataclasses.replace(periodic, clean=True))
    assert [m.get_type() for m in clean.parse_buffer(late)] == ["COMMAND_LONG"]


def test_a_stream_silent_since_before_a_restart_keeps_its_clock_across_a_crash():
    companion = _sender()
    rx, guard = _receiver()
    rx.parse_buffer(_arm(companion))
    first = guard.snapshot(clean=True)
    # restarted 5 s later (our clock); the stream stays silent; a periodic save; then a packet
    # and a crash before the next save
    later, later_guard = _receiver()
    later_guard.restore(first, now=first.timestamp + 5 * 100_000)
    periodic = later_guard.snapshot(clean=False)
    companion.signing.timestamp = first.timestamp + 5 * 100_000      # its clock, 5 s on too
    late = _arm(companion)
    assert [m.get_type() for m in later.parse_buffer(late)] == ["COMMAND_LONG"]
    again, again_guard = _receiver()
    again_guard.restore(periodic)
    assert again.parse_buffer(late) in ([], None) and again_guard.rejected["replay"] == 1


def test_the_saver_saves_periodically_and_cleanly_at_stop(tmp_path):
    _, guard = _receiver()
    f = SigningStateFile(tmp_path / "s.json")
    saver = StateSaver(guard, f, period_s=0.01).start()
    for _ in range(500):                                  # until two periodic saves happened
        if saver.saves >= 2:
            break
        time.sleep(0.01)
    periodic = f.load(guard.fingerprint)
    assert saver.saves >= 2 and not periodic.clean
    before = guard.snapshot(clean=True).timestamp
    assert saver.stop() is True and saver.stop() is False                 # once, idempotent
    got = f.load(guard.fingerprint)
    assert got.clean and got.timestamp >= before


def test_a_failing_save_is_reported_once_and_never_raises(tmp_path):
    _, guard = _receiver()
    errors = []
    saver = StateSaver(guard, SigningStateFile(tmp_path / "no-such-dir" / "s.json"),
                       on_error=errors.append)
    assert saver.save(clean=False) is False and saver.save(clean=False) is False
    assert len(errors) == 1 and "not saved" in errors[0] and KEY.hex() not in errors[0]


def test_the_companion_link_keeps_its_state_and_refuses_a_replay_after_a_restart(tmp_path):
    import socket

    from companion.link import CompanionLink, LinkError
    from netutil import free_port
    path = tmp_path / "signing-state.json"
    port = free_port()
    ap = mavlink.MAVLink(None, 1, 1)
    S.enable(ap, KEY)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    hb = lambda: ap.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0).pack(ap)
    try:
        link = CompanionLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_state=path).start()
        try:
            captured = hb()
            sock.sendto(captured, dest)
            assert link.wait_heartbeat(5.0), link.counters
        finally:
            link.close()                                     # the clean save
        saved = SigningStateFile(path).load(key_fingerprint(KEY))
        assert saved.clean and (0, 1, 1) in saved.streams
        link = CompanionLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_state=path).start()
        try:
            sock.sendto(captured, dest)
            for _ in range(500):                             # until the reader thread judged it
                if link.counters["signing_rejected_replay"]:
                    break
                time.sleep(0.01)
            assert link.counters["signing_rejected_replay"] == 1 and not link.wait_heartbeat(0.0)
            sock.sendto(hb(), dest)                          # the genuine autopilot goes on
            assert link.wait_heartbeat(5.0), link.counters
        finally:
            link.close()
        path.write_text("{")
        with pytest.raises(LinkError, match=f"signing state {path}: not JSON"):
            CompanionLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_state=path)
    finally:
        sock.close()
