"""MAVLink 2 signing (mavwire/signing.py, both programs' one guard): key parsing, the guard against
pymavlink's own signing as the independent reference (each signs, the other verifies; the same
decisions on genuine traffic, and where and why the guard decides otherwise), the config/CLI
surface, and a signed session that survives an unsigned garbage datagram arriving first."""
import os
import select
import socket
import subprocess
import sys
import time

import pytest
import yaml
from hypothesis import given, settings, strategies as st

import mavwire.signing as S
from companion.config import REDACTED, ConfigError, load_config, parse_config
from companion.link import CompanionLink
from companion.mav import mavlink
from mavref import pymavlink_signing
from netutil import free_port

KEY_HEX = "7f3c0a9be15d24c86a0f4e37b29c5d18e6a4f0b3c7d2918e5a6b4c3d2e1f0a9b"
KEY = bytes.fromhex(KEY_HEX)
OTHER_KEY = bytes.fromhex("11" * 32)


def leaks(text, key_hex=KEY_HEX) -> bool:
    """True if any 8 consecutive hex digits of the key appear in text (either case)."""
    low = text.lower()
    return any(key_hex[i:i + 8] in low for i in range(len(key_hex) - 7))


# ----------------------------------------------------------------- key parsing
@pytest.mark.parametrize("text", [KEY_HEX, KEY_HEX.upper(), f"  {KEY_HEX}\n"])
def test_hex_keys(text):
    assert S.parse_key(text) == KEY


def test_key_files(tmp_path):
    f = tmp_path / "key"
    f.write_text(KEY_HEX + "\n")
    assert S.parse_key(f"@{f}") == KEY


@pytest.mark.parametrize("text, problem", [
    ("", "64 hex digits or @FILE"),
    (KEY_HEX[:-1], "got 63 characters"),
    (KEY_HEX + "0", "got 65 characters"),
    (KEY_HEX[:-1] + "g", "other than 0-9 a-f"),
    ("0" * 64, "all zeros"),
    ("@", "needs a file name"),
])
def test_bad_keys_name_the_problem_and_never_echo_the_key(text, problem):
    with pytest.raises(S.SigningKeyError) as e:
        S.parse_key(text)
    msg = str(e.value)
    assert problem in msg and "\n" not in msg and not leaks(msg)


def test_bad_key_files(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(S.SigningKeyError, match="cannot read key file .*nope"):
        S.parse_key(f"@{missing}")
    short = tmp_path / "short"
    short.write_text(KEY_HEX[:40])
    with pytest.raises(S.SigningKeyError) as e:
        S.parse_key(f"@{short}")
    assert "got 40 characters" in str(e.value) and not leaks(str(e.value))
    binary = tmp_path / "bin"
    binary.write_bytes(KEY)      # raw bytes instead of hex
    with pytest.raises(S.SigningKeyError, match="non-text bytes|hex digits"):
        S.parse_key(f"@{binary}")


# ----------------------------------------------------------------- the guard
def _arm(m):
    return m.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0).pack(m)


def test_guard_accepts_signed_rejects_unsigned_bad_and_replayed_and_counts_by_kind():
    seen = []
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    g = S.enable(rx, KEY)
    g.bind({}, lambda kind, mid: seen.append((kind, mid)))
    companion = mavlink.MAVLink(None, 1, 191)
    S.enable(companion, KEY)
    pkt = _arm(companion)
    assert pkt[2] & 1 and len(pkt) > 13                 # signed on the wire
    assert [m.get_type() for m in rx.parse_buffer(pkt)] == ["COMMAND_LONG"]
    assert rx.parse_buffer(pkt) == []                   # the same packet again: replay
    unsigned = mavlink.MAVLink(None, 1, 191)
    assert rx.parse_buffer(_arm(unsigned)) == []
    wrong = mavlink.MAVLink(None, 1, 191)
    S.enable(wrong, OTHER_KEY)
    assert rx.parse_buffer(_arm(wrong)) == []
    assert g.rejected == {"unsigned": 1, "bad_signature": 1, "replay": 1}
    assert seen == [("replay", 76), ("unsigned", 76), ("bad_signature", 76)]
    # RADIO_STATUS (radio modems inject it) is the one message accepted unsigned
    radio = unsigned.radio_status_encode(200, 190, 100, 80, 60, 0, 0).pack(unsigned)
    assert [m.get_type() for m in rx.parse_buffer(radio)] == ["RADIO_STATUS"]
    assert sum(g.rejected.values()) == 3
    # our own packet reflected back to us is refused too
    own = rx.heartbeat_encode(2, 12, 0, 0, 0).pack(rx)
    assert rx.parse_buffer(own) == [] and g.rejected["replay"] == 2


def test_a_forged_packet_with_a_future_timestamp_does_not_lock_out_the_real_sender():
    """pymavlink records a stream's timestamp before it checks the HMAC: one forged packet stamped
    far in the future would make every genuine packet after it a 'replay'. The guard checks the
    HMAC first."""
    companion = mavlink.MAVLink(None, 1, 191)
    S.enable(companion, KEY)
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    g = S.enable(rx, KEY)
    assert rx.parse_buffer(_arm(companion))              # stream (0, 1, 191) known
    forger = mavlink.MAVLink(None, 1, 191)
    S.enable(forger, OTHER_KEY)
    forger.signing.timestamp = 2 ** 48 - 10
    assert rx.parse_buffer(_arm(forger)) == [] and g.rejected["bad_signature"] == 1
    msgs = rx.parse_buffer(_arm(companion))
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"], g.rejected


def test_plain_pymavlink_is_locked_out_by_that_forged_packet():
    """Why the guard has its own check: the same sequence with pymavlink's setup alone."""
    from companion.mav import mavutil  # noqa: F401  (v2 dialect)
    companion = mavlink.MAVLink(None, 1, 191)
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    forger = mavlink.MAVLink(None, 1, 191)
    for m, key in ((companion, KEY), (rx, KEY), (forger, OTHER_KEY)):
        m.signing.secret_key, m.signing.sign_outgoing = key, True
        m.signing.timestamp = S.now_timestamp()
    forger.signing.timestamp = 2 ** 48 - 10
    assert rx.parse_buffer(_arm(companion))[0].get_type() == "COMMAND_LONG"
    rx.parse_buffer(_arm(forger))
    assert rx.parse_buffer(_arm(companion))[0].get_type() == "BAD_DATA"


def test_outgoing_timestamps_follow_the_wall_clock_and_increase():
    m = mavlink.MAVLink(None, 1, 1)
    S.enable(m, KEY)
    stamps = []
    for _ in range(3):
        pkt = m.heartbeat_encode(2, 12, 0, 0, 0).pack(m)
        stamps.append(int.from_bytes(pkt[-12:-6], "little"))
    assert stamps[0] < stamps[1] < stamps[2]
    assert abs(stamps[0] - S.now_timestamp()) < 5 * S.UNITS_PER_S


def test_unknown_message_ids_must_be_signed_too():
    """pymavlink returns messages of ids it does not know before any signature check."""
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    g = S.enable(rx, KEY)
    tx = mavlink.MAVLink(None, 1, 191)
    raw = bytearray(_arm(tx))
    raw[7:10] = (60000).to_bytes(3, "little")       # an id the dialect lacks; CRC is not checked
    assert rx.parse_buffer(bytes(raw)) == [] and g.rejected["unsigned"] == 1


# ----------------------------------------------------------------- against pymavlink's own signing
def _sender(sys_id=1, comp_id=191):
    return mavlink.MAVLink(None, sys_id, comp_id)


def _pymavlink_receiver(**kw):
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    return pymavlink_signing(rx, KEY, **kw)


def _guarded_receiver():
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    return rx, S.enable(rx, KEY)


def test_what_the_guard_signs_pymavlink_verifies_with_the_link_id_and_the_timestamp():
    tx = _sender()
    S.enable(tx, KEY, link_id=7)
    rx = _pymavlink_receiver()
    pkts = [_arm(tx), tx.heartbeat_encode(2, 12, 0, 0, 0).pack(tx),
            tx.set_actuator_control_target_encode(5, 0, 1, 1, [0.5] * 8).pack(tx)]
    got = [m for p in pkts for m in rx.parse_buffer(p)]
    assert [m.get_type() for m in got] == ["COMMAND_LONG", "HEARTBEAT", "SET_ACTUATOR_CONTROL_TARGET"]
    assert all(m._signed and m._link_id == 7 for m in got)
    stamp = int.from_bytes(pkts[-1][-12:-6], "little")
    assert rx.signing.stream_timestamps == {(7, 1, 191): stamp}
    wrong = _sender()
    S.enable(wrong, OTHER_KEY, link_id=7)
    assert [m.get_type() for m in rx.parse_buffer(_arm(wrong))] == ["BAD_DATA"]


def test_what_pymavlink_signs_the_guard_accepts_and_a_wrong_key_it_refuses():
    rx, g = _guarded_receiver()
    tx = pymavlink_signing(_sender(), KEY, link_id=3)
    got = rx.parse_buffer(_arm(tx)) + rx.parse_buffer(tx.heartbeat_encode(2, 12, 0, 0, 0).pack(tx))
    assert [m.get_type() for m in got] == ["COMMAND_LONG", "HEARTBEAT"] and all(m._signed for m in got)
    assert set(rx.signing.stream_timestamps) == {(3, 1, 191)}
    assert g.rejected == {"unsigned": 0, "bad_signature": 0, "replay": 0}
    assert rx.parse_buffer(_arm(pymavlink_signing(_sender(), OTHER_KEY, link_id=3))) == []
    assert g.rejected["bad_signature"] == 1


def test_a_sender_behind_the_wall_clock_is_a_stale_stream_to_pymavlink_but_the_guard_never_is():
    """pymavlink stamps its first packet when signing is set up and adds 1 (10 us) per packet
    after, so a sender set up two minutes ago that sent little since is more than the 60 s a
    fresh peer allows a new stream behind; the guard's stamp never falls behind the wall clock."""
    two_minutes_ago = S.now_timestamp() - 120 * S.UNITS_PER_S
    behind = pymavlink_signing(_sender(), KEY, timestamp=two_minutes_ago)
    assert [m.get_type() for m in _pymavlink_receiver().parse_buffer(_arm(behind))] == ["BAD_DATA"]
    guarded = _sender()
    S.enable(guarded, KEY)
    guarded.signing.timestamp = two_minutes_ago           # as if set up two minutes ago
    assert [m.get_type() for m in _pymavlink_receiver().parse_buffer(_arm(guarded))] == ["COMMAND_LONG"]


# (sender, link id, timestamp offset from now in 10 us units, forged): offsets keep 1 s away from
# the 60 s new-stream limit, so the wall clock moving while the test runs cannot decide a case
_OFFSETS = st.one_of(st.integers(-7200 * S.UNITS_PER_S, -61 * S.UNITS_PER_S),
                     st.integers(-59 * S.UNITS_PER_S, 3600 * S.UNITS_PER_S),
                     st.sampled_from([0, 1, 2, -1]))
_PACKETS = st.lists(st.tuples(st.sampled_from([(1, 191), (2, 1), (1, 190)]), st.sampled_from([0, 1]),
                              _OFFSETS, st.booleans()), min_size=1, max_size=12)


@given(packets=_PACKETS, repeat=st.integers(0, 11))
@settings(max_examples=200)
def test_the_guard_decides_genuine_traffic_as_pymavlink_does_and_no_forgery_changes_it(packets, repeat):
    """Each packet signed by pymavlink with its link id and timestamp (or forged: the other key);
    one of them sent twice. On the genuine packets the guard accepts exactly what pymavlink
    accepts (new-stream age, replays per (link id, system, component), the receiver's own
    timestamp following what it accepts), as if the forgeries had never been sent; pymavlink
    itself, fed the forgeries too, may then refuse genuine packets (the lock-out above)."""
    now = S.now_timestamp()
    wire = []
    for (sys_id, comp), link_id, offset, forged in packets:
        tx = pymavlink_signing(_sender(sys_id, comp), OTHER_KEY if forged else KEY, link_id=link_id,
                               timestamp=now + offset)
        wire.append((forged, _arm(tx)))
    wire.insert(repeat % (len(wire) + 1), wire[repeat % len(wire)])
    reference = _pymavlink_receiver(timestamp=now)
    expected = [[m.get_type() for m in reference.parse_buffer(p)] == ["COMMAND_LONG"]
                for forged, p in wire if not forged]
    rx, g = _guarded_receiver()
    decided = [(forged, [m.get_type() for m in rx.parse_buffer(p)] == ["COMMAND_LONG"]) for forged, p in wire]
    assert [ok for forged, ok in decided if not forged] == expected
    assert not any(ok for forged, ok in decided if forged)
    assert g.rejected["bad_signature"] == sum(f for f, _ in wire)


# ----------------------------------------------------------------- config and CLI surface
def test_config_key_is_validated_and_redacted(tmp_path):
    cfg = parse_config({"link": {"signing_key": KEY_HEX}})
    assert cfg.signing_key() == KEY
    text = cfg.to_yaml()
    assert REDACTED in text and not leaks(text)
    assert yaml.safe_load(text)["link"]["signing_key"] == REDACTED
    assert cfg.get("link.signing_key") == KEY_HEX          # the live config keeps it
    assert parse_config({}).signing_key() is None
    assert "signing_key: null" in parse_config({}).to_yaml()
    for bad, problem in ((KEY_HEX[:-2], "got 62 characters"), ("@/nonexistent/k", "cannot read key file")):
        with pytest.raises(ConfigError) as e:
            parse_config({"link": {"signing_key": bad}})
        assert e.value.key == "link.signing_key" and problem in str(e.value) and not leaks(str(e.value))


def test_unquoted_numeric_key_in_yaml_is_refused_without_echo(tmp_path):
    digits = "1234567890" * 6 + "1234"          # 64 digits: YAML reads an integer
    f = tmp_path / "c.yaml"
    f.write_text(f"link:\n  signing_key: {digits}\n")
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert e.value.key == "link.signing_key" and "quoted string" in str(e.value)
    assert not leaks(str(e.value), digits) and e.value.where and e.value.where.endswith(":2:3")


def test_broken_yaml_details_do_not_quote_the_key(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text(f"link:\n  signing_key: '{KEY_HEX}\n  connection: [\n")
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert not leaks(str(e.value)) and not leaks(e.value.details)


@pytest.mark.parametrize("argv", [
    ["-m", "companion", "fly", "--signing-key", KEY_HEX[:-1]],
    ["-m", "companion", "sitl", "--signing-key", KEY_HEX + "zz"],
    ["-m", "sitl_plant", "run", "--signing-key", KEY_HEX[:-3]],
    ["-m", "sitl_plant", "run", "--signing-key", "@/nonexistent/key"],
])
def test_cli_bad_key_is_one_line_naming_the_option_exit_2(argv):
    p = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=30)
    assert p.returncode == 2, p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert "--signing-key" in last and "Traceback" not in p.stderr
    assert not leaks(p.stderr + p.stdout)


def test_companion_sitl_refuses_both_signing_options():
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--signing", "--signing-key", KEY_HEX],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "not both" in p.stderr and not leaks(p.stderr)


# ----------------------------------------------------------------- garbage first
GARBAGE = [b"\xfe\x09" + os.urandom(30), b"\xfd" + os.urandom(40), os.urandom(7), b"\x00" * 300]


@pytest.mark.parametrize("garbage", GARBAGE, ids=["v1-magic", "v2-magic", "random", "zeros"])
def test_companion_signed_session_survives_an_unsigned_garbage_datagram_first(garbage):
    port = free_port()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", heartbeat_hz=20.0, signing_key=KEY).start()
    mav_before, guard = link.conn.mav, link.signing
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.sendto(garbage, ("127.0.0.1", port))           # the very first datagram
        # pymavlink's own receive path would auto-detect the version from these bytes
        link.conn.auto_mavlink_version(garbage)
        ap = mavlink.MAVLink(None, 1, 1)
        S.enable(ap, KEY)
        time.sleep(0.1)
        sock.sendto(ap.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0).pack(ap),
                    ("127.0.0.1", port))
        assert link.wait_heartbeat(2.0), link.counters
        assert link.conn.mav is mav_before and link.conn.mav.signing.secret_key == KEY
        assert link.conn.first_byte is False and link.conn.WIRE_PROTOCOL_VERSION == "2.0"
        # the garbage is counted as bad data, or (a frame of an id the dialect lacks) as unsigned
        r = guard.rejected
        assert link.counters["bad_data"] + r["unsigned"] >= 1 and r["bad_signature"] == r["replay"] == 0
        # and what the companion sends is signed with the key
        sock.settimeout(2.0)
        data, _ = sock.recvfrom(4096)
        assert data[0] == 0xFD and data[2] & 1
        assert [m.get_type() for m in ap.parse_buffer(data)] == ["HEARTBEAT"]
    finally:
        link.close()
        sock.close()


@pytest.mark.parametrize("garbage", GARBAGE, ids=["v1-magic", "v2-magic", "random", "zeros"])
def test_plant_signed_session_survives_an_unsigned_garbage_datagram_first(garbage):
    from sitl_plant.airframe import load_airframe
    from sitl_plant.autopilot.endpoint import MavlinkEndpoint
    from sitl_plant.autopilot.flight_controller import FlightController
    from sitl_plant.autopilot.mav import open_link
    port = free_port()
    conn = open_link(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    ep = MavlinkEndpoint(conn, FlightController(load_airframe()))
    mav_before = conn.mav
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.sendto(garbage, ("127.0.0.1", port))
        conn.auto_mavlink_version(garbage)
        companion = mavlink.MAVLink(None, 1, 191)
        S.enable(companion, KEY)
        sock.sendto(companion.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(companion),
                    ("127.0.0.1", port))
        end = time.monotonic() + 2.0
        while ep.counters["commands_received"] == 0 and time.monotonic() < end:
            select.select([conn.port], [], [], 0.05)
            ep.poll(0.0)
        assert ep.counters["commands_received"] == 1, ep.counters
        assert conn.mav is mav_before and conn.mav.signing.secret_key == KEY
        r = ep.signing.rejected
        assert ep.counters["bad_data"] + r["unsigned"] >= 1 and r["bad_signature"] == r["replay"] == 0
        sock.settimeout(2.0)
        got = []
        while "COMMAND_ACK" not in got:    # a STATUSTEXT about the garbage comes first
            data, _ = sock.recvfrom(4096)
            assert data[0] == 0xFD and data[2] & 1            # everything the plant sends is signed
            got += [m.get_type() for m in companion.parse_buffer(data)]
        assert "BAD_DATA" not in got
    finally:
        conn.close()
        sock.close()
