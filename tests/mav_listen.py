"""An independent MAVLink listener (a helper process, not a test module), as a ground station
would be: `python tests/mav_listen.py PORT` binds 127.0.0.1:PORT and prints one JSON line per
STATUSTEXT and per HEARTBEAT whose system_status changed, from the companion (component 191):
    {"statustext": TEXT, "severity": N}    {"system_status": N}
until stdin closes or SIGINT/SIGTERM."""
import json
import os
import select
import signal
import socket
import sys

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

COMPANION_COMPONENT = 191


def main() -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", int(sys.argv[1])))
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    last_status = None
    print(json.dumps({"ready": True}), flush=True)
    while True:
        ready, _, _ = select.select([sock, sys.stdin], [], [], 0.5)
        if sys.stdin in ready and not os.read(sys.stdin.fileno(), 4096):
            return 0
        if sock not in ready:
            continue
        data = sock.recv(65535)
        for m in mav.parse_buffer(data) or []:
            if m.get_srcComponent() != COMPANION_COMPONENT:
                continue
            if m.get_type() == "STATUSTEXT":
                text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
                print(json.dumps({"statustext": text.split("\0")[0], "severity": m.severity}), flush=True)
            elif m.get_type() == "HEARTBEAT" and m.system_status != last_status:
                last_status = m.system_status
                print(json.dumps({"system_status": m.system_status}), flush=True)
        mav.buf, mav.buf_index = bytearray(), 0


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(0)
