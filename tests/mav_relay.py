"""A UDP relay between the plant and the companion that a test controls (a helper process, not a
test module): `python tests/mav_relay.py LISTEN_PORT COMPANION_PORT [COPY_PORT]`.
With COPY_PORT, every datagram the companion sends is also copied to 127.0.0.1:COPY_PORT (a
ground station's view of what PX4 forwards from the companion: tests/mav_listen.py).

The plant sends to 127.0.0.1:LISTEN_PORT (`--connect udpout:127.0.0.1:LISTEN_PORT`); each datagram
is forwarded to the companion at 127.0.0.1:COMPANION_PORT from the relay's second socket, and what
the companion sends back there goes to the plant's address. Neither program is changed.
Commands, one per line on stdin, each answered by one JSON line on stdout:
    drop      stop forwarding in both directions (datagrams are read and discarded)
    pass      forward again
    status    {"forwarding", "dropped", "forwarded", "armed", "main_mode", "sub_mode",
               "system_status", "landed_state", "z_m", "max_tilt_deg", "tilt_deg", ...}
    quit      exit
The relay parses what the plant sends (whether forwarded or dropped) to report the vehicle as
the autopilot tells it: so a test can see the plant land and disarm while the link is cut.
"""
import json
import math
import os
import select
import socket
import sys

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402


def main() -> int:
    listen_port, companion_port = int(sys.argv[1]), int(sys.argv[2])
    copy_to = ("127.0.0.1", int(sys.argv[3])) if len(sys.argv) > 3 else None
    plant_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant_side.bind(("127.0.0.1", listen_port))
    comp_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    comp_side.bind(("127.0.0.1", 0))
    companion = ("127.0.0.1", companion_port)
    plant_addr = None
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    st = {"forwarding": True, "dropped": 0, "forwarded": 0, "armed": None, "main_mode": None,
          "sub_mode": None, "system_status": None, "landed_state": None, "z_m": None,
          "tilt_deg": None, "max_tilt_deg": 0.0, "max_tilt_while_dropped_or_after_deg": 0.0,
          "t_boot_s": None, "cut_at_t_s": None, "heartbeats": 0, "offboard_requests": 0,
          "offboard_requests_at_cut": None}
    cmav = mavlink.MAVLink(None)
    cmav.robust_parsing = True
    cut_seen = False
    print(json.dumps({"ready": True}), flush=True)
    stdin = sys.stdin.fileno()
    buf = b""
    while True:
        ready, _, _ = select.select([plant_side, comp_side, stdin], [], [], 0.5)
        for r in ready:
            if r is stdin:
                chunk = os.read(stdin, 4096)
                if not chunk:
                    return 0
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    cmd = line.decode().strip()
                    if cmd == "drop":
                        st["forwarding"] = False
                        cut_seen = True
                        st["cut_at_t_s"] = st["t_boot_s"]
                        st["offboard_requests_at_cut"] = st["offboard_requests"]
                    elif cmd == "pass":
                        st["forwarding"] = True
                    elif cmd == "quit":
                        print(json.dumps(st), flush=True)
                        return 0
                    print(json.dumps(st), flush=True)
                continue
            data, addr = r.recvfrom(65535)
            if r is plant_side:
                plant_addr = addr
                for m in mav.parse_buffer(data) or []:
                    t = m.get_type()
                    if t == "HEARTBEAT" and m.get_srcComponent() == 1:
                        st["heartbeats"] += 1
                        st["armed"] = bool(m.base_mode & 128)
                        st["main_mode"] = (m.custom_mode >> 16) & 0xFF
                        st["sub_mode"] = (m.custom_mode >> 24) & 0xFF
                        st["system_status"] = m.system_status
                    elif t == "EXTENDED_SYS_STATE":
                        st["landed_state"] = m.landed_state
                    elif t == "LOCAL_POSITION_NED":
                        st["z_m"] = m.z
                    elif t == "ATTITUDE":
                        st["t_boot_s"] = m.time_boot_ms * 1e-3
                        # angle of body z from world z: cos(tilt) = cos(roll) cos(pitch),
                        # written with atan2 to stay accurate near level
                        cr, sr, sp = math.cos(m.roll), math.sin(m.roll), math.sin(m.pitch)
                        tilt = math.degrees(math.atan2(math.sqrt(sr * sr + cr * cr * sp * sp),
                                                       cr * math.cos(m.pitch)))
                        st["tilt_deg"] = tilt
                        st["max_tilt_deg"] = max(st["max_tilt_deg"], tilt)
                        if cut_seen:
                            st["max_tilt_while_dropped_or_after_deg"] = max(
                                st["max_tilt_while_dropped_or_after_deg"], tilt)
                            key = ("max_tilt_in_failsafe_deg" if st["main_mode"] != 6
                                   else "max_tilt_before_failsafe_deg")
                            st[key] = max(st.get(key, 0.0), tilt)
                            if st["main_mode"] != 6 and "failsafe_at_t_s" not in st:
                                st["failsafe_at_t_s"] = st["t_boot_s"]
                mav.buf = bytearray()     # a packet never spans datagrams
                mav.buf_index = 0
                mav.expected_length = mavlink.HEADER_LEN_V1 + 2
                dest_sock, dest = comp_side, companion
            else:
                for m in cmav.parse_buffer(data) or []:     # DO_SET_MODE OFFBOARD from the companion
                    if (m.get_type() == "COMMAND_LONG" and m.command == 176 and int(m.param2) == 6
                            and m.confirmation == 0):
                        st["offboard_requests"] += 1
                cmav.buf = bytearray()
                cmav.buf_index = 0
                cmav.expected_length = mavlink.HEADER_LEN_V1 + 2
                dest_sock, dest = plant_side, plant_addr
                if copy_to is not None:
                    try:
                        comp_side.sendto(data, copy_to)
                    except OSError:
                        pass
            if not st["forwarding"] or dest is None:
                st["dropped"] += 1
                continue
            try:
                dest_sock.sendto(data, dest)
                st["forwarded"] += 1
            except OSError:
                st["dropped"] += 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:    # the test's stop_process() sends SIGINT
        sys.exit(0)
