"""A seeded flood of bad datagrams at a UDP port (a helper process, not a test module):
`python tests/mav_flood.py PORT SEED RATE_HZ` floods 127.0.0.1:PORT until stdin closes or says
"stop", then prints one JSON line {kind: datagrams sent}. Kinds (drawn uniformly):
    random        1..300 random bytes
    truncated     a valid ATTITUDE frame (system 1, component 1) cut short
    corrupted     a valid ATTITUDE frame with one byte changed (CRC no longer matches)
    attitude_nan  ATTITUDE claiming system 1 component 1 with NaN / inf in one or more fields
    position_nan  LOCAL_POSITION_NED claiming system 1 component 1 with NaN / inf fields
    other_system  a well-formed ATTITUDE from system 7 (rolled 1 rad)
"""
import json
import math
import os
import random
import select
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

KINDS = ("random", "truncated", "corrupted", "attitude_nan", "position_nan", "other_system")
BAD = (math.nan, math.inf, -math.inf)


def main() -> int:
    port, seed, rate = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    rng = random.Random(seed)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    sent = dict.fromkeys(KINDS, 0)

    def fields(n):
        v = [rng.uniform(-1.0, 1.0) for _ in range(n)]
        for i in rng.sample(range(n), rng.randint(1, n)):
            v[i] = rng.choice(BAD)
        return v

    def good_frame():
        return ap.attitude_encode(rng.randrange(2**32), *[rng.uniform(-0.1, 0.1) for _ in range(6)]).pack(ap)

    period = 1.0 / rate
    next_t = time.monotonic()
    stdin = sys.stdin.fileno()
    print(json.dumps({"ready": True}), flush=True)
    while True:
        r, _, _ = select.select([stdin], [], [], max(0.0, next_t - time.monotonic()))
        if r:
            line = os.read(stdin, 4096)
            if not line or b"stop" in line:
                break
        kind = rng.choice(KINDS)
        if kind == "random":
            data = bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
        elif kind == "truncated":
            f = good_frame()
            data = f[:rng.randint(1, len(f) - 1)]
        elif kind == "corrupted":
            f = bytearray(good_frame())
            i = rng.randrange(1, len(f))      # keep the magic byte: the parser reads the frame
            f[i] ^= rng.randint(1, 255)
            data = bytes(f)
        elif kind == "attitude_nan":
            data = ap.attitude_encode(rng.randrange(2**32), *fields(6)).pack(ap)
        elif kind == "position_nan":
            data = ap.local_position_ned_encode(rng.randrange(2**32), *fields(6)).pack(ap)
        else:
            data = other.attitude_encode(rng.randrange(2**32), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(other)
        try:
            sock.sendto(data, dest)
            sent[kind] += 1
        except OSError:
            pass
        next_t += period
    print(json.dumps(sent), flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(0)
