"""MAVLink 2 message signing on one pymavlink connection (key parsing, checking, counting).

Both programs use it (companion/link.py, sitl_plant/autopilot/endpoint.py); it needs no dialect:
the pymavlink MAVLink object it guards brings its own. tests/test_signing.py checks it against
pymavlink's own signing as the independent reference (each side signs, the other verifies).

What pymavlink does (dialects/v20 `MAVLink.decode`): with `signing.secret_key` set, a signed
message goes through `check_signature`; an unsigned one, or a signed one that failed, is offered
to `allow_unsigned_callback(mav, msg_id)`; a message neither accepts raises MAVError("Invalid
signature"), which `robust_parsing` turns into a BAD_DATA message. `SigningGuard` uses those hooks:
- its own `check_signature`: the HMAC is checked FIRST, then the timestamp (pymavlink records a
  stream's timestamp before it checks the HMAC, so one forged packet with a far-future timestamp
  would make every later genuine packet of that stream look replayed);
- the outgoing timestamp never falls behind the wall clock (pymavlink only adds 1 per packet, so
  a long-running sender drifts back in time until a new peer rejects it as a stale stream);
- rejections are counted by kind (unsigned, bad_signature, replay) and reported per message to an
  `on_reject(kind, msg_id)` callback; the BAD_DATA they become is filtered out of
  `parse_buffer`, so a signing rejection is not also counted as garbage;
- our own packets reflected back to us count as replays (pymavlink sees them as a new stream);
- messages of ids the dialect does not know skip pymavlink's signature check altogether: they
  are checked here and dropped unless correctly signed.
Only RADIO_STATUS (109, injected by radio modems) is accepted unsigned, as in PX4.
The state a restart needs (our timestamp, every stream's last one) is `snapshot()` /
`restore()`, kept in a file by mavwire/signing_state.py.

A key is 32 bytes, given as 64 hex digits or as @FILE (a file holding the 64 hex digits). No
message of this module ever contains the key or any part of it.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import string
import struct
import time
from pathlib import Path

from .signing_state import SavedSigning, key_fingerprint
from .signing_state import restore as restore_state

KEY_BYTES = 32
KINDS = ("unsigned", "bad_signature", "replay")
KIND_TEXT = {"unsigned": "unsigned", "bad_signature": "badly signed", "replay": "replayed"}
ALLOWED_UNSIGNED_IDS = frozenset({109})       # RADIO_STATUS
REJECTION_REASON = "Invalid signature"        # pymavlink's MAVError text for a refused message
EPOCH_2015_S = 1420070400                     # MAVLink signing epoch, 2015-01-01 00:00 UTC
UNITS_PER_S = 100_000                         # timestamp unit: 10 us
NEW_STREAM_MAX_AGE = 60 * UNITS_PER_S         # a stream first seen with an older timestamp is a replay
COUNTER_PREFIX = "signing_rejected_"
MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13                            # link id (1) + timestamp (6) + signature (6)


class SigningKeyError(ValueError):
    """A key that cannot be used. The text names the problem, never the key."""


def _hex_key(text: str, what: str) -> bytes:
    s = text.strip()
    if len(s) != 2 * KEY_BYTES:
        raise SigningKeyError(f"{what} must be {2 * KEY_BYTES} hex digits (a {KEY_BYTES}-byte key), "
                              f"got {len(s)} characters")
    if any(c not in string.hexdigits for c in s):
        raise SigningKeyError(f"{what} must be {2 * KEY_BYTES} hex digits (a {KEY_BYTES}-byte key), "
                              f"got characters other than 0-9 a-f")
    key = bytes.fromhex(s)
    if not any(key):
        raise SigningKeyError(f"{what} is all zeros (MAVLink's 'signing off' key)")
    return key


def parse_key(text) -> bytes:
    """HEX (64 hex digits) or @FILE (a file holding them, surrounding whitespace ignored) -> the
    32-byte key. Raises SigningKeyError; the caller prefixes the option or config key name."""
    if not isinstance(text, str) or not text.strip():
        raise SigningKeyError(f"expected {2 * KEY_BYTES} hex digits or @FILE")
    s = text.strip()
    if not s.startswith("@"):
        return _hex_key(s, "the key")
    path = s[1:]
    if not path:
        raise SigningKeyError("@FILE needs a file name after the @")
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read key file {path}: {exc.strerror or type(exc).__name__}") from None
    try:
        body = data.decode("ascii")
    except UnicodeDecodeError:
        raise SigningKeyError(f"key file {path} must hold {2 * KEY_BYTES} hex digits "
                              f"(it holds non-text bytes)") from None
    return _hex_key(body, f"key file {path}")


def new_key() -> bytes:
    """A fresh random 32-byte key (os.urandom)."""
    while True:
        key = os.urandom(KEY_BYTES)
        if any(key):
            return key


def now_timestamp() -> int:
    """The signing timestamp of this instant: 10 us units since 2015-01-01 UTC."""
    return max(0, int((time.time() - EPOCH_2015_S) * UNITS_PER_S))


def _wall_clock_signing(base):
    """pymavlink's MAVLinkSigning whose `timestamp` never falls behind the wall clock."""

    class WallClockSigning(base):
        @property
        def timestamp(self):
            return max(self._ts, now_timestamp())

        @timestamp.setter
        def timestamp(self, value):
            self._ts = int(value)

    return WallClockSigning


class SigningGuard:
    """Signs everything `mav` sends and rejects unsigned, badly signed and replayed input.

    counters: dict of `signing_rejected_<kind>` (see `bind`); on_reject(kind, msg_id) is called
    for each rejected message, in the parser's thread.
    """

    def __init__(self, mav, key: bytes, link_id: int = 0, allowed_unsigned=ALLOWED_UNSIGNED_IDS):
        if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_BYTES:
            raise SigningKeyError(f"a signing key is {KEY_BYTES} bytes")
        self.mav = mav
        self.allowed_unsigned = frozenset(allowed_unsigned)
        self.counters = {COUNTER_PREFIX + k: 0 for k in KINDS}
        self.accepted_unsigned = 0
        self.on_reject = None
        self._failed: str | None = None       # kind of the signed message check_signature just refused
        sig = _wall_clock_signing(type(mav.signing))()
        sig.secret_key = bytes(key)
        sig.sign_outgoing = True
        sig.link_id = int(link_id)
        sig.allow_unsigned_callback = self._allow_unsigned
        sig.timestamp = now_timestamp()
        mav.signing = sig
        self._key = bytes(key)
        self.fingerprint = key_fingerprint(key)   # names this key's saved state (signing_state.py)
        self._accepted_at = {}        # stream -> our timestamp when its last packet was accepted
        self._parse_buffer = mav.parse_buffer
        # instance attributes shadow the class's methods: decode() calls self.check_signature,
        # the programs call mav.parse_buffer
        mav.check_signature = self._check_signature
        mav.parse_buffer = self.parse_buffer

    def __repr__(self) -> str:          # never the key
        return f"<SigningGuard link_id={self.mav.signing.link_id} {self.counters}>"

    def bind(self, counters: dict, on_reject=None) -> None:
        """Count into `counters` (a program's own counter dict) from now on."""
        for k, v in self.counters.items():
            counters[k] = counters.get(k, 0) + v
        self.counters = counters
        self.on_reject = on_reject

    @property
    def rejected(self) -> dict:
        """{kind: count} of rejected messages."""
        return {k: self.counters[COUNTER_PREFIX + k] for k in KINDS}

    # ------------------------------------------------------------------ state across restarts
    def snapshot(self, clean: bool) -> SavedSigning:
        """What a restart needs (mavwire/signing_state.py): our timestamp, every stream's last
        one. Safe from another thread (the dict is copied under the GIL)."""
        sig = self.mav.signing
        now = int(sig.timestamp)
        streams, seen = dict(sig.stream_timestamps), dict(self._accepted_at)
        return SavedSigning(now, {k: (v, seen.get(k, now)) for k, v in streams.items()},
                            bool(clean))

    def restore(self, saved: SavedSigning | None, now: int | None = None) -> None:
        """Start from a saved state (before the first packet): our timestamp at least one save
        period past the saved one, each stream refused what it had already sent."""
        ts, floors = restore_state(saved, now_timestamp() if now is None else now)
        sig = self.mav.signing
        sig.timestamp = max(sig._ts, ts)
        for stream, (t, at) in floors.items():
            if t > sig.stream_timestamps.get(stream, -1):
                sig.stream_timestamps[stream] = t
                self._accepted_at[stream] = at         # when it sent that, on our clock

    # ------------------------------------------------------------------ pymavlink hooks
    def _check_signature(self, msgbuf, src_system: int, src_component: int) -> bool:
        kind = self._verify(msgbuf, src_system, src_component)
        if kind is None:
            return True
        self._failed = kind
        return False

    def _verify(self, msgbuf, src_system: int, src_component: int) -> str | None:
        """None if msgbuf (a whole signed MAVLink 2 packet) is genuine and new, else the kind."""
        sig = self.mav.signing
        if len(msgbuf) < 12 + SIGNATURE_LEN:
            return "bad_signature"
        expected = hashlib.sha256(self._key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            return "bad_signature"
        if (src_system, src_component) == (self.mav.srcSystem, self.mav.srcComponent):
            return "replay"        # our own packet sent back to us (a new stream to pymavlink)
        link_id = msgbuf[-13]
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        stamp = tlow + (thigh << 32)
        stream = (link_id, src_system, src_component)
        last = sig.stream_timestamps.get(stream)
        if last is not None:
            if stamp <= last:
                return "replay"
        elif stamp + NEW_STREAM_MAX_AGE < sig.timestamp:
            return "replay"
        sig.stream_timestamps[stream] = stamp
        sig.timestamp = max(sig._ts, stamp)
        self._accepted_at[stream] = sig.timestamp     # (the getter: never behind the clock)
        return None

    def _allow_unsigned(self, mav, msg_id: int) -> bool:
        failed, self._failed = self._failed, None
        if failed is None and msg_id in self.allowed_unsigned:
            self.accepted_unsigned += 1
            return True
        self._reject(failed or "unsigned", msg_id)
        return False

    def _reject(self, kind: str, msg_id: int) -> None:
        self.counters[COUNTER_PREFIX + kind] += 1
        if self.on_reject is not None:
            self.on_reject(kind, msg_id)

    def parse_buffer(self, data):
        """mav.parse_buffer without the BAD_DATA of signing rejections (counted here instead) and
        without messages of unknown ids that are not correctly signed."""
        msgs = self._parse_buffer(data)
        if not msgs:
            return msgs
        out = []
        for m in msgs:
            mtype = m.get_type()
            if mtype == "BAD_DATA":
                if getattr(m, "reason", None) == REJECTION_REASON:
                    continue
            elif mtype.startswith("UNKNOWN_"):
                if not self._unknown_ok(m):
                    continue
            out.append(m)
        return out

    def _unknown_ok(self, m) -> bool:
        buf = bytearray(m.get_msgbuf())
        if len(buf) < 10 or buf[0] != 0xFD:     # MAVLink 1: never signed
            self._reject("unsigned", buf[5] if len(buf) > 5 else -1)
            return False
        mid = buf[7] | buf[8] << 8 | buf[9] << 16
        if not buf[2] & MAVLINK_IFLAG_SIGNED:
            if mid in self.allowed_unsigned:
                return True
            self._reject("unsigned", mid)
            return False
        kind = self._verify(buf, buf[5], buf[6])
        if kind is not None:
            self._reject(kind, mid)
            return False
        return True


def enable(mav, key: bytes, link_id: int = 0) -> SigningGuard:
    """Set up signing on a pymavlink MAVLink object (before its first packet)."""
    return SigningGuard(mav, key, link_id)


def message_name(mavlink_module, msg_id: int) -> str:
    cls = mavlink_module.mavlink_map.get(msg_id)
    return getattr(cls, "msgname", None) or f"message {msg_id}"
