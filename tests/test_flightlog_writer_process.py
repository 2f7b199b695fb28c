"""The flight log's writer process (companion/flightlog/writer_process.py), in this process.

``_Writer`` is the writer process's work loop; ``child_main`` only bootstraps it after the fork.
Here both run in the test process (so mutmut's per-test tracing reaches them): a ring in a
bytearray that the test fills slot by slot as ``FlightLogWriter`` does, the real control and
status pipes, an MCAP writer on a file in tmp_path with the header, schemas and channels that
``FlightLogWriter`` writes (``writer._start_file``). The file is read back with the project's
reader (``open_log``) and the status pipe's reports are unpickled. The loop's flush deadline is
driven by an injected clock (``time.monotonic`` of the module). The end-to-end writer tests
(test_flightlog_writer.py, test_flightlog_crash.py) check the same code through a real fork."""
import errno
import io
import math
import os
import pickle
import struct

import pytest
import zstandard
from mcap.reader import make_reader
import mcap.writer as mcap_writer

import companion.flightlog.writer_process as wp
from companion.flightlog import FlightLogWriter, open_log
from companion.flightlog import ring as r
from companion.flightlog.writer import _start_file
from companion.flightlog.writer_process import _media, _t_ns

FRAME = struct.Struct("!i")


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def slot_values(t, state=None, setpoint=None, axes=None, command=None, motors=None, timing=None):
    """(present, the 87 SLOT values) of one tick, in ring.SLOT order (seq, crc filled by commit).
    state: 16 floats (quat wxyz, euler, rates, pos, vel); setpoint: (4 floats, pos or None,
    vel or None, phase code); axes: {axis index: 8 floats}; command: (8 floats, mode code);
    motors: floats; timing: (period, compute, missed)."""
    v = [0] * 87
    v[3] = t
    present = 0
    if state is not None:
        present |= r.STATE
        v[4:20] = state
    if setpoint is not None:
        present |= r.SETPOINT
        head, pos, vel, code = setpoint
        v[20:24] = head
        v[24:27] = pos or (math.nan,) * 3
        v[27:30] = vel or (math.nan,) * 3
        v[30], v[31], v[32] = code, pos is not None, vel is not None
    if axes is not None:
        present |= r.AXES
        for i, vals in axes.items():
            v[33 + 8 * i: 41 + 8 * i] = vals
        v[57] = sum(1 << i for i in axes)
    if command is not None:
        present |= r.COMMAND
        v[58:66], v[66] = command
    if motors is not None:
        present |= r.MOTORS
        v[67] = len(motors)
        v[68:68 + len(motors)] = motors
    if timing is not None:
        present |= r.TIMING
        v[84:87] = timing
    v = [float(x) if i not in (0, 1, 2, 30, 31, 32, 57, 66, 67, 86) else int(x) for i, x in enumerate(v)]
    return present, v


# each kind's values in the SLOT tuple
REGIONS = {r.STATE: (4, 20), r.SETPOINT: (20, 33), r.AXES: (33, 58), r.COMMAND: (58, 67),
           r.MOTORS: (67, 84), r.TIMING: (84, 87)}
STATE = (1.0, 0.0, 0.0, 0.0, 0.01, -0.02, 0.5, 0.1, 0.2, 0.3, 1.0, 2.0, -3.0, 0.4, 0.5, 0.6)


class Rig:
    """A writer-process work loop in this process, on a ring the test fills."""

    def __init__(self, tmp_path, n_slots=8, flush_interval_s=1.0, display_period_s=0.125, file=None,
                 attachments=None):
        self.path = tmp_path / "log.mcap"
        self.file = file if file is not None else open(self.path, "wb")
        self.mcap, self.channels = _start_file(self.file, {"run": {"scenario": "rig"}},
                                               attachments or {})
        self.n = n_slots
        self.buf = bytearray(r.ring_bytes(n_slots))
        self.view = memoryview(self.buf)
        self.w_index = 0
        self.ctl_r, self.ctl_w = os.pipe()
        self.st_r, self.st_w = os.pipe()
        self.args = (self.buf, n_slots, self.mcap, self.file, self.channels, self.ctl_r, self.st_w,
                     flush_interval_s, "rig-source", display_period_s)
        self._writer = None

    @property
    def w(self):
        if self._writer is None:
            self._writer = wp._Writer(*self.args)
        return self._writer

    def tick(self, t, **kinds):
        """Fill the next slot kind by kind as FlightLogWriter does: the kinds this tick lacks keep
        what an older tick left in the slot (the ring wraps), then seal it."""
        present, v = slot_values(t, **kinds)
        off = r.slot_offset(self.w_index, self.n)
        cur = list(r.SLOT.unpack_from(self.view, off))
        for kind, (a, b) in REGIONS.items():
            if present & kind:
                cur[a:b] = v[a:b]
        r.SLOT.pack_into(self.view, off, *cur)
        r.commit(self.view, off, self.w_index + 1, present, t)
        self.w_index += 1
        r.U64.pack_into(self.buf, 0, self.w_index)

    def torn(self):
        """A slot counted as written whose seal never became visible (a wrong seq)."""
        off = r.slot_offset(self.w_index, self.n)
        r.SEQ_CRC.pack_into(self.view, off, 0, 0)
        self.w_index += 1
        r.U64.pack_into(self.buf, 0, self.w_index)

    def drop(self, total):
        r.U64.pack_into(self.buf, 16, total)

    def send(self, *msg):
        data = pickle.dumps(msg)
        os.write(self.ctl_w, FRAME.pack(len(data)) + data)

    def run(self, close=True):
        """Ask for close (or close the pipe: the control process died), run the loop to its end.
        -> the reports from the status pipe."""
        if close:
            self.send("close")
        os.close(self.ctl_w)
        self.w.run()
        self.w.status.close()
        os.close(self.ctl_r)
        return self.reports()

    def loop(self):
        """Run the loop as it is (the test sends "close" itself); -> the reports."""
        self.w.run()
        self.w.status.close()
        os.close(self.ctl_w)
        os.close(self.ctl_r)
        return self.reports()

    def reports(self):
        out = []
        with os.fdopen(self.st_r, "rb") as f:
            while True:
                try:
                    out.append(pickle.load(f))
                except EOFError:
                    return out


def events(log):
    return [(t, m["level"], m["message"], m["name"]) for t, m in log.messages("/events")]


def test_ticks_strings_events_and_late_attachments_round_trip(tmp_path):
    g = Rig(tmp_path, attachments={"config.yaml": b"a: 1\n"})
    g.send("str", 1, "path")
    g.send("str", 2, "actuator")
    axes = {0: (0.1, 0.2, 0.3, 0.4, 0.5, 99.0, 0.7, 98.0), 2: (1.1, 1.2, 1.3, 1.4, 1.5, 97.0, 1.7, 96.0)}
    refs = [((1.0, 2.0, -3.5), None), (None, (0.25, -0.5, 0.75)), ((4.0, 5.0, 6.0), (7.0, 8.0, 9.0))]
    for i in range(3):
        t = 10.0 + 0.25 * i
        g.tick(t, state=STATE, setpoint=((0.03, -0.04, 0.5, 98.1), *refs[i], 1),
               axes=axes, command=((0.5, -0.5, 0.1, 77.0, 0.01, -0.01, 0.02, 0.2), 2),
               motors=(0.2, 0.21, 0.22), timing=(0.004, 0.0007, (-1, 7, 2 ** 40)[i]))
    g.send("event", 10.25, 2, "armed")
    g.send("attach", "network_adapted.json", b'{"w": [1]}')
    g.send("attach", "trace.csv", b"a,b\n")
    reports = g.run()
    log = open_log(g.path)
    assert log.complete and log.problem is None
    assert log.count("/tick") == 3
    ticks = [m for _, m in log.messages("/tick")]
    assert [t for t, _ in log.messages("/tick")] == [10.0, 10.25, 10.5]
    st = ticks[0]["state"]
    assert st["quat"] == {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0}
    assert st["euler"] == {"roll": f32(0.01), "pitch": f32(-0.02), "yaw": 0.5}
    assert st["rates_frd"] == {"p": f32(0.1), "q": f32(0.2), "r": f32(0.3)}
    assert st["pos_ned"] == {"x": 1.0, "y": 2.0, "z": -3.0}
    assert st["vel_ned"] == {"x": f32(0.4), "y": 0.5, "z": f32(0.6)}
    sp = ticks[0]["setpoint"]
    assert (sp["roll_d"], sp["pitch_d"], sp["yaw_d"], sp["thrust_n"]) == (f32(0.03), f32(-0.04), 0.5, f32(98.1))
    assert sp["pos_ned_d"] == {"x": 1.0, "y": 2.0, "z": -3.5} and sp["vel_ned_d"] is None
    assert sp["phase"] == "path"
    sp = ticks[1]["setpoint"]          # a velocity reference alone, then both
    assert sp["pos_ned_d"] is None and sp["vel_ned_d"] == {"x": 0.25, "y": -0.5, "z": 0.75}
    assert sp["phase"] == "path" and sp["thrust_n"] == f32(98.1)
    sp = ticks[2]["setpoint"]
    assert sp["pos_ned_d"] == {"x": 4.0, "y": 5.0, "z": 6.0} and sp["vel_ned_d"] == {"x": 7.0, "y": 8.0, "z": 9.0}
    ax = ticks[2]["axes"]
    assert ax["pitch"] is None
    assert {k: ax["roll"][k] for k in ("z1", "z2", "z3", "nn", "u", "u_obs")} == {
        "z1": f32(0.1), "z2": f32(0.2), "z3": f32(0.3), "nn": f32(0.4), "u": 0.5, "u_obs": f32(0.7)}
    assert ax["yaw"]["z1"] == f32(1.1) and ax["yaw"]["u_obs"] == f32(1.7) and ax["yaw"]["u"] == 1.5
    # u_sat and x_d are the command torque and the setpoint attitude (not the slot's 99, 98)
    assert ax["roll"]["u_sat"] == 0.5 and ax["roll"]["x_d"] == f32(0.03)
    assert ax["yaw"]["u_sat"] == f32(0.1) and ax["yaw"]["x_d"] == 0.5
    cmd = ticks[0]["command"]
    assert cmd["torque_nm"] == {"roll": 0.5, "pitch": -0.5, "yaw": f32(0.1)}
    assert cmd["normalized"] == {"roll": f32(0.01), "pitch": f32(-0.01), "yaw": f32(0.02), "thrust": f32(0.2)}
    assert cmd["mode"] == "actuator" and cmd["thrust_n"] == f32(98.1)    # the setpoint's
    assert ticks[0]["motors"]["outputs"] == [f32(0.2), f32(0.21), f32(0.22)]
    tm = [m["timing"] for m in ticks]
    assert [m["missed"] for m in tm] == [0, 7, 0xFFFFFFFF]       # negative -> 0, capped at u32
    assert tm[0]["period_s"] == f32(0.004) and tm[0]["compute_s"] == f32(0.0007)
    assert events(log) == [(10.25, 2, "armed", "rig-source")]
    assert [m for _, m in log.messages("/events")] == [{
        "timestamp": {"sec": 10, "nsec": 250_000_000}, "level": 2, "message": "armed",
        "name": "rig-source", "file": "", "line": 0}]
    assert log.attachments == {"config.yaml": b"a: 1\n", "network_adapted.json": b'{"w": [1]}',
                               "trace.csv": b"a,b\n"}
    with open(g.path, "rb") as f:
        late = {a.name: (a.media_type, a.log_time) for a in make_reader(f).iter_attachments()
                if a.name != "config.yaml"}
    assert late == {"network_adapted.json": ("application/json", 10_500_000_000),
                    "trace.csv": ("text/csv", 10_500_000_000)}    # at the last tick's time
    n = sum(log.count(tp) for tp in log.mcap_topics())
    assert reports == [("done", {"messages_written": n, "encode_errors": 0, "failed": False})]
    assert n == 3 + 3 + (3 + 1) + 1   # ticks, poses, tf (+ enu once: 1 s not over), the event


def test_a_reused_slot_gives_only_the_kinds_its_tick_has(tmp_path):
    g = Rig(tmp_path, n_slots=2)
    axes = {i: (0.5,) * 8 for i in range(3)}
    g.tick(1.0, state=STATE, axes=axes, command=((0.1,) * 8, 0), motors=(0.3,) * 4,
           setpoint=((0.0, 0.0, 0.0, 50.0), (1.0, 1.0, 1.0), (2.0, 2.0, 2.0), 0))
    g.tick(2.0, timing=(0.001, 0.0002, 3))
    assert g.w._drain() == 2
    g.tick(3.0, state=STATE)                        # slot 0 again: the axes etc. of t = 1 are there
    g.tick(4.0, timing=(0.002, 0.0003, 4))          # slot 1 again
    reports = g.run()
    ticks = [m for _, m in open_log(g.path).messages("/tick")]
    assert [sorted(k for k in ("state", "setpoint", "axes", "command", "motors", "timing")
                   if m[k] is not None) for m in ticks] == [
        ["axes", "command", "motors", "setpoint", "state"], ["timing"], ["state"], ["timing"]]
    assert ticks[3]["timing"] == {"period_s": f32(0.002), "compute_s": f32(0.0003), "missed": 4}
    assert reports[-1][1]["encode_errors"] == 0


def test_display_views_at_their_own_rate_and_enu_once_a_vehicle_second(tmp_path):
    g = Rig(tmp_path, n_slots=16, display_period_s=0.125)
    q = (math.cos(0.25), 0.0, 0.0, math.sin(0.25))
    for t in (0.0, 0.0625, 0.125, 0.25, 0.25, 1.0, 1.0625, 2.5):
        g.tick(t, state=q + STATE[4:10] + ((-4.0, 5.0, -6.0) if t == 2.5 else STATE[10:13]) + STATE[13:])
    g.tick(3.0, timing=(0.004, 0.001, 0))           # no state: no display views
    g.run()
    log = open_log(g.path)
    poses = list(log.messages("/vehicle/pose"))
    assert [t for t, _ in poses] == [0.0, 0.125, 0.25, 1.0, 2.5]
    t, pose = poses[-1]
    assert pose["frame_id"] == "ned" and pose["timestamp"] == {"sec": 2, "nsec": 500_000_000}
    assert pose["pose"]["position"] == {"x": -4.0, "y": 5.0, "z": -6.0}
    assert pose["pose"]["orientation"] == {"x": 0.0, "y": 0.0, "z": math.sin(0.25), "w": math.cos(0.25)}
    tfs = list(log.messages("/tf"))
    body = [(t, m) for t, m in tfs if m["child_frame_id"] == "base_link"]
    enu = [(t, m) for t, m in tfs if m["parent_frame_id"] == "enu"]
    assert [t for t, _ in body] == [0.0, 0.125, 0.25, 1.0, 2.5] and len(tfs) == 5 + 3
    assert all(m["parent_frame_id"] == "ned" for _, m in body)
    assert body[1][1]["translation"] == {"x": 1.0, "y": 2.0, "z": -3.0}
    assert body[1][1]["rotation"] == {"x": 0.0, "y": 0.0, "z": math.sin(0.25), "w": math.cos(0.25)}
    assert body[1][1]["timestamp"] == {"sec": 0, "nsec": 125_000_000}
    assert [t for t, _ in enu] == [0.0, 1.0, 2.5]
    s2 = math.sqrt(0.5)
    assert all(m["child_frame_id"] == "ned" and m["rotation"] == {"x": s2, "y": s2, "z": 0.0, "w": 0.0}
               and m["translation"] is None for _, m in enu)        # unset: zero
    assert enu[1][1]["timestamp"] == {"sec": 1, "nsec": 0}


def test_a_dead_control_process_still_gets_every_tick_and_a_finished_file(tmp_path):
    g = Rig(tmp_path, n_slots=2048)
    g.send("str", 1, "hover")
    for i in range(1500):             # more than one batch (1024) still in the ring
        g.tick(0.001 * (i + 1), timing=(0.001, 0.0002, i))
    g.send("event", 0.5, 1, "still here")
    reports = g.run(close=False)      # the pipe ends without "close"
    log = open_log(g.path)
    assert log.complete and log.count("/tick") == 1500
    assert [m["timing"]["missed"] for _, m in log.messages("/tick")][-3:] == [1497, 1498, 1499]
    assert events(log) == [(0.5, 1, "still here", "rig-source"),
                           (1.5, 3, "flight log: the control process ended without closing the log; "
                                    "the writer process finished it", "rig-source")]
    assert reports == [("done", {"messages_written": 1502, "encode_errors": 0, "failed": False})]
    assert g.w.parent_gone and g.w.eof


@pytest.mark.parametrize("buffering", [-1, 0])
def test_a_raw_unbuffered_file_gets_the_whole_log_too(tmp_path, buffering):
    # mcap wraps a raw file (FileIO, open(..., buffering=0)) in a BufferedWriter: its finish()
    # left the footer and the last chunk there, and closing the raw file lost them (the file
    # then held the 173-byte header only, though the writer said "done")
    f = open(tmp_path / "log.mcap", "wb", buffering=buffering)
    g = Rig(tmp_path, file=f)
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    g.tick(1.25, timing=(0.001, 0.0002, 0))
    assert g.run() == [("done", {"messages_written": 2, "encode_errors": 0, "failed": False})]
    log = open_log(g.path)
    assert log.complete and log.count("/tick") == 2 and f.closed


def test_a_raw_file_through_the_forked_writer_process(tmp_path):
    p = tmp_path / "raw.mcap"
    with FlightLogWriter(p, {}, fileobj=open(p, "wb", buffering=0)) as w:
        for i in range(100):
            w.timing(1.0 + 0.01 * i, 0.01, 0.001, i)
    log = open_log(p)
    assert log.complete and log.count("/tick") == 100


def test_a_close_is_not_a_dead_parent(tmp_path):
    g = Rig(tmp_path)
    g.tick(2.0, timing=(0.001, 0.0002, 0))
    g.run()
    assert events(open_log(g.path)) == [] and not g.w.parent_gone and g.w.closing


def test_dropped_ticks_are_said_once_per_change_with_their_count(tmp_path):
    g = Rig(tmp_path)
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    g.drop(5)
    assert g.w._drain() == 1
    g.drop(7)
    g.tick(2.0, timing=(0.001, 0.0002, 0))
    assert g.w._drain() == 1
    assert g.w._drain() == 0                         # no new drops: nothing more said
    g.run()
    assert events(open_log(g.path)) == [
        (0.0, 3, "flight log queue full: dropped 5 ticks (total 5)", "rig-source"),   # before any tick
        (1.0, 3, "flight log queue full: dropped 2 ticks (total 7)", "rig-source")]


def test_a_slot_that_never_seals_is_given_up_after_the_stuck_limit(tmp_path):
    g = Rig(tmp_path)
    g.torn()
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    assert [g.w._drain() for _ in range(wp._STUCK_LIMIT)] == [0] * 50   # retried 50 times
    assert g.w.ring.stuck == 50 and g.w.encode_errors == 0
    assert g.w._drain() == 1                         # the 51st look skips it and takes the next
    assert g.w.encode_errors == 1 and g.w.ring.stuck == 0
    reports = g.run()
    assert open_log(g.path).count("/tick") == 1
    assert reports == [("done", {"messages_written": 1, "encode_errors": 1, "failed": False})]


def test_ticks_that_cannot_be_encoded_are_counted_and_the_first_is_said(tmp_path):
    g = Rig(tmp_path)
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    g.tick(math.nan, timing=(0.001, 0.0002, 0))
    g.tick(math.inf, timing=(0.001, 0.0002, 0))
    g.tick(1.5, timing=(0.001, 0.0002, 0))
    reports = g.run()
    log = open_log(g.path)
    assert [t for t, _ in log.messages("/tick")] == [1.0, 1.5]
    assert events(log) == [(1.0, 4, "flight log: cannot encode a tick: ValueError('non-finite time nan')",
                            "rig-source")]
    assert reports == [("done", {"messages_written": 3, "encode_errors": 2, "failed": False})]


def test_an_event_without_a_usable_time_is_logged_at_the_last_tick(tmp_path):
    g = Rig(tmp_path)
    g.tick(3.25, timing=(0.001, 0.0002, 0))
    g.w._drain()
    g.send("event", math.nan, 4, "nan time")
    g.send("event", None, 5, "no time")
    g.send("event", -2.0, 2, "before boot")
    g.run()
    assert events(open_log(g.path)) == [(0.0, 2, "before boot", "rig-source"),
                                        (3.25, 4, "nan time", "rig-source"),
                                        (3.25, 5, "no time", "rig-source")]


def test_control_frames_split_across_reads_and_several_in_one(tmp_path):
    g = Rig(tmp_path)
    a = pickle.dumps(("str", 1, "x" * 300))
    b = pickle.dumps(("event", 1.0, 2, "two"))
    frames = FRAME.pack(len(a)) + a + FRAME.pack(len(b)) + b
    os.write(g.ctl_w, frames[:3])                    # not even a whole length
    g.w._read_pipe(0.0)
    assert g.w.codes == {} and len(g.w.inbox) == 3
    os.write(g.ctl_w, frames[3:200])                 # the length, part of the first frame
    g.w._read_pipe(0.0)
    assert g.w.codes == {} and len(g.w.inbox) == 200
    os.write(g.ctl_w, frames[200:])                  # the rest of it and all of the second
    g.w._read_pipe(0.0)
    assert g.w.codes == {1: "x" * 300} and g.w.inbox == bytearray() and g.w.messages_written == 1
    g.w._read_pipe(0.0)                              # nothing there: returns at once
    assert not g.w.closing and not g.w.eof
    g.run()
    assert events(open_log(g.path)) == [(1.0, 2, "two", "rig-source")]


def test_a_string_is_waited_for_when_its_tick_comes_first(tmp_path):
    g = Rig(tmp_path)
    g.tick(1.0, setpoint=((0.0, 0.0, 0.0, 50.0), None, None, 1))
    g.tick(2.0, setpoint=((0.0, 0.0, 0.0, 50.0), None, None, 2))
    g.send("str", 1, "climb")                        # in the pipe, not read yet
    assert g.w._drain() == 2                         # code 2 never comes: "?"
    g.run()
    assert [m["setpoint"]["phase"] for _, m in open_log(g.path).messages("/tick")] == ["climb", "?"]


class DiskFullAfter(io.RawIOBase):
    """A file that takes `budget` bytes, then fails every write with ENOSPC (as a full disk)."""

    def __init__(self, path, budget: int):
        self.f, self.budget, self.written, self.failures, self.closed_by_writer = open(path, "wb"), budget, 0, 0, False

    def writable(self):
        return True

    def tell(self):
        return self.written

    def write(self, b):
        room = self.budget - self.written
        if room <= 0:
            self.failures += 1
            raise OSError(errno.ENOSPC, "No space left on device")
        b = bytes(b)[:room]                      # a short write, then ENOSPC (as a disk fills)
        self.written += len(b)
        self.f.write(b)
        return len(b)

    def flush(self):
        self.f.flush()

    def close(self):
        self.closed_by_writer = True
        self.f.close()
        super().close()


def test_a_full_disk_at_the_end_stops_the_log_once_and_says_so(tmp_path):
    f = DiskFullAfter(tmp_path / "log.mcap", 300)    # the header (212 B) fits, the ticks' chunk does not
    g = Rig(tmp_path, n_slots=64, file=f)
    for i in range(40):
        g.tick(1.0 + i / 64, state=STATE)
    g.send("attach", "late.json", b"{}")
    reports = g.run()
    text = ("flight log stopped at t = 1.609 s: No space left on device (51 messages written); "
            "control continues")
    assert reports == [("error", errno.ENOSPC, text, None),    # no tick ever reached the file
                       ("done", {"messages_written": 52, "encode_errors": 0, "failed": True})]
    assert g.w.failed and f.closed_by_writer and f.failures >= 1
    log = open_log(g.path)                           # what was flushed before the failure reads
    assert not log.complete and log.count("/tick") == 0


def test_a_failure_mid_flight_stops_logging_and_the_loop_ends_at_close(tmp_path, monkeypatch):
    g = Rig(tmp_path, flush_interval_s=1.0)
    clock = iter([0.0, 2.0, 2.1, 2.2, 2.3])
    monkeypatch.setattr(wp.time, "monotonic", lambda: next(clock))

    def full(*a):
        raise RuntimeError("the disk went away")
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    g.w.mcap.flush = full                            # the flush deadline's flush fails
    calls = []
    real_event = g.w._event
    g.w._event = lambda *a: calls.append(a) or real_event(*a)
    g.send("event", 1.0, 2, "before the close")      # read before the failure: written
    g.send("close")
    reports = g.loop()
    text = ("flight log stopped at t = 1.000 s: RuntimeError('the disk went away') "
            "(2 messages written); control continues")
    assert reports == [("error", 0, text, None),
                       ("done", {"messages_written": 3, "encode_errors": 0, "failed": True})]
    assert calls[-1] == (1.0, 4, text)               # the attempt at an ERROR event
    assert g.w.ring.pending() == 0


def test_events_and_ticks_after_a_failure_are_not_written(tmp_path):
    g = Rig(tmp_path)
    g.w._stop_logging(OSError(errno.EIO, "Input/output error"))
    g.w._stop_logging(OSError(errno.ENOSPC, "second"))           # said once only
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    g.send("event", 1.0, 2, "after")
    reports = g.run()
    assert g.w.messages_written == 1                 # only the ERROR event of the failure
    assert g.w.ring.pending() == 1                   # the tick was never taken
    assert reports == [("error", errno.EIO, "flight log stopped at t = 0.000 s: Input/output error "
                                            "(0 messages written); control continues", None),
                       ("done", {"messages_written": 1, "encode_errors": 0, "failed": True})]


def test_an_oserror_without_strerror_is_named_by_its_text(tmp_path):
    g = Rig(tmp_path)
    g.w._stop_logging(OSError("plain"))
    assert g.run()[0] == ("error", None, "flight log stopped at t = 0.000 s: plain "
                                         "(0 messages written); control continues", None)


def test_the_file_is_flushed_every_flush_interval_when_there_is_something_new(tmp_path, monkeypatch):
    g = Rig(tmp_path, flush_interval_s=1.0)
    g.tick(0.25, timing=(0.001, 0.0002, 0))
    g.tick(0.5, timing=(0.001, 0.0002, 0))
    flushed, seen, now = [], {}, [0.0]
    real_flush = g.w.mcap.flush

    def flush():
        flushed.append(now[0])
        real_flush()
    g.w.mcap.flush = flush

    def at_1_7():
        seen["ticks"] = open_log(g.path).count("/tick")      # what the first flush put in the file
        g.tick(0.75, timing=(0.001, 0.0002, 0))

    # the loop's clock, call by call (the first sets the first deadline, 1.0), and what happens then
    script = [0.0, 0.5, 1.0, (1.7, at_1_7), 2.0, 2.5,
              (3.1, lambda: g.tick(1.0, timing=(0.001, 0.0002, 0))),   # 3.1: due, nothing new
              (4.0, lambda: g.send("close"))]                          # 4.0: before 4.1
    calls = [0]

    def monotonic():
        k = calls[0]
        calls[0] += 1
        step = script[k] if k < len(script) else 4.05
        t, action = step if isinstance(step, tuple) else (step, None)
        now[0] = t
        if action:
            action()
        return t
    monkeypatch.setattr(wp.time, "monotonic", monotonic)
    reports = g.loop()
    assert flushed == [1.0, 2.0, 4.05] and seen == {"ticks": 2} and calls[0] == 9   # (+ after finish)
    log = open_log(g.path)
    assert log.complete and log.count("/tick") == 4
    assert reports == [("done", {"messages_written": 4, "encode_errors": 0, "failed": False})]


@pytest.mark.parametrize("name, media", [
    ("config.yaml", "application/yaml"), ("A.YML", "application/yaml"), ("net.json", "application/json"),
    ("notes.txt", "text/plain"), ("trace.CSV", "text/csv"), ("model.bin", "application/octet-stream"),
    ("noext", "application/octet-stream")])
def test_attachment_media_type_by_extension(name, media):
    assert _media(name) == media


def test_log_time_in_ns():
    assert _t_ns(1.5) == 1_500_000_000 and _t_ns(2) == 2_000_000_000
    assert _t_ns(1e-9 * 0.6) == 1 and _t_ns(-0.25) == 0                 # rounded; never negative
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="non-finite time"):
            _t_ns(bad)


class Exited(BaseException):
    pass


@pytest.fixture
def bootstrap(monkeypatch):
    """child_main in this process: os._exit raises, the fd closing and SIGINT are recorded."""
    seen = {}

    def exit_(code):
        raise Exited(code)
    monkeypatch.setattr(wp.os, "_exit", exit_)
    monkeypatch.setattr(wp, "_close_other_fds", lambda keep: seen.setdefault("keep", set(keep)))
    monkeypatch.setattr(wp.signal, "signal", lambda sig, h: seen.setdefault("signal", (sig, h)))
    monkeypatch.setattr(mcap_writer, "zstandard", mcap_writer.zstandard)    # restored afterwards
    return seen


@pytest.mark.parametrize("small", [True, False, None])
def test_child_main_runs_the_loop_and_exits_0(tmp_path, bootstrap, small):
    g = Rig(tmp_path, display_period_s=0.5)
    for t in (1.0, 1.25, 1.5):
        g.tick(t, state=STATE)
    g.send("event", 1.0, 2, "hello")
    g.send("close")
    buf, n, mcap, file, channels, ctl_r, st_w, flush_s, source, display_s = g.args
    file_fd = file.fileno()
    with pytest.raises(Exited) as e:
        wp.child_main(buf, n, mcap, file, channels, ctl_r, st_w, flush_s, source, display_s,
                      keep_fds={ctl_r, st_w}, **({} if small is None else {"small": small}))
    small = True if small is None else small         # the default: the small chunks
    assert e.value.args == (0,) and file.closed
    assert bootstrap["signal"] == (wp.signal.SIGINT, wp.signal.SIG_IGN)
    assert bootstrap["keep"] == {0, 1, 2, ctl_r, st_w, file_fd}
    assert isinstance(mcap_writer.zstandard, wp._ChunkCompressor) is small
    os.close(g.ctl_w)
    os.close(ctl_r)
    assert g.reports() == [("done", {"messages_written": 3 + 2 * 2 + 1 + 1, "encode_errors": 0,
                                     "failed": False})]
    log = open_log(g.path)
    assert log.count("/tick") == 3 and events(log) == [(1.0, 2, "hello", "rig-source")]
    assert [t for t, _ in log.messages("/vehicle/pose")] == [1.0, 1.5]      # every 0.5 s


def test_child_main_keeps_no_descriptor_for_a_file_without_one_and_exits_1_on_a_crash(tmp_path, bootstrap):
    g = Rig(tmp_path, file=io.BytesIO())
    buf, n, mcap, file, channels, ctl_r, st_w, flush_s, source, display_s = g.args
    with pytest.raises(Exited) as e:        # status fd -1: the loop cannot even start
        wp.child_main(buf, n, mcap, file, channels, ctl_r, -1, flush_s, source, display_s,
                      keep_fds={ctl_r}, small=False)
    assert e.value.args == (1,) and bootstrap["keep"] == {0, 1, 2, ctl_r}
    for fd in (ctl_r, g.ctl_w, g.st_r, st_w):
        os.close(fd)


def test_close_other_fds_closes_all_but_the_kept_ones(monkeypatch):
    closed = []

    def close(fd):
        closed.append(fd)
        if fd == 7:
            raise OSError(errno.EBADF, "gone already")
    monkeypatch.setattr(wp.os, "listdir", lambda d: ["0", "1", "2", "5", "7", "9"] if d == "/proc/self/fd" else 1 / 0)
    monkeypatch.setattr(wp.os, "close", close)
    wp._close_other_fds({0, 1, 2, 5})
    assert closed == [7, 9]                   # one that fails does not stop the rest

    def no_proc(d):
        raise OSError(errno.ENOENT, "no /proc")
    monkeypatch.setattr(wp.os, "listdir", no_proc)
    closed.clear()
    wp._close_other_fds({0, 1, 2, 5, 1000})
    assert closed == [fd for fd in range(3, 1024) if fd not in (5, 1000)]


def test_chunk_compressor_is_zstd_smaller_than_the_default_level(tmp_path):
    # a second of ticks as the writer process encodes them: ordinary zstd, and smaller than
    # mcap's level 3 (on real flights ~0.42 against ~0.54: bench/bench_flightlog.py)
    g = Rig(tmp_path, n_slots=1024)
    for i in range(1000):
        g.tick(1.0 + 0.001 * i, state=STATE[:10] + (1.0 + 1e-4 * i, 2.0, -3.0 - 1e-3 * i) + STATE[13:],
               timing=(0.001, 0.0002 + 1e-7 * (i % 7), i // 50))
    g.run()
    with open(g.path, "rb") as f:
        raw = b"".join(m.data for _, _, m in make_reader(f).iter_messages(topics=["/tick"]))
    ours = wp._ChunkCompressor().compress(raw)
    assert zstandard.ZstdDecompressor().decompress(ours, max_output_size=len(raw)) == raw
    level3 = zstandard.compress(raw)                  # what mcap would use
    assert len(ours) < len(level3)


def test_a_drain_takes_at_most_one_batch(tmp_path):
    g = Rig(tmp_path, n_slots=2048)
    for i in range(1500):
        g.tick(0.001 * (i + 1), timing=(0.001, 0.0002, i))
    assert [g.w._drain(), g.w._drain(), g.w._drain()] == [1024, 476, 0]
    g.run()


def test_every_slot_given_up_is_counted(tmp_path):
    g = Rig(tmp_path)
    g.torn()
    g.torn()
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    assert [g.w._drain() for _ in range(101)] == [0] * 100 + [1]   # 51 looks each, then the tick
    assert g.w.encode_errors == 2
    assert g.run() == [("done", {"messages_written": 1, "encode_errors": 2, "failed": False})]


def test_a_known_string_is_not_waited_for_an_unknown_one_a_tenth_of_a_second(tmp_path):
    g = Rig(tmp_path)
    g.send("str", 1, "climb")
    g.w._read_pipe(0.0)
    waits = []
    real = g.w._read_pipe
    g.w._read_pipe = lambda timeout: waits.append(timeout) or real(timeout)
    g.tick(1.0, setpoint=((0.0, 0.0, 0.0, 50.0), None, None, 1))
    assert g.w._drain() == 1 and waits == []
    g.tick(2.0, setpoint=((0.0, 0.0, 0.0, 50.0), None, None, 2))
    assert g.w._drain() == 1 and waits == [0.1]
    g.w._read_pipe = real
    g.run()


def scripted_clock(monkeypatch, script, after):
    """time.monotonic of the loop: script[k] (a value, or (value, action)) on its k-th call."""
    calls = [0]

    def monotonic():
        k = calls[0]
        calls[0] += 1
        step = script[k] if k < len(script) else after
        t, action = step if isinstance(step, tuple) else (step, None)
        if action:
            action()
        return t
    monkeypatch.setattr(wp.time, "monotonic", monotonic)
    return calls


def test_no_flush_while_nothing_new_was_written(tmp_path, monkeypatch):
    g = Rig(tmp_path, flush_interval_s=1.0)
    flushed = []
    real_flush = g.w.mcap.flush
    g.w.mcap.flush = lambda: flushed.append(len(flushed)) or real_flush()
    scripted_clock(monkeypatch, [0.0, (1.5, lambda: g.send("close"))], 1.6)
    g.loop()
    assert flushed == [0]                            # only the one after finish()
    assert open_log(g.path).complete


def test_the_loop_waits_on_the_pipe_only_when_there_was_nothing_to_write(tmp_path, monkeypatch):
    g = Rig(tmp_path, flush_interval_s=10.0)
    g.tick(1.0, timing=(0.001, 0.0002, 0))
    waits = []
    real = g.w._read_pipe
    g.w._read_pipe = lambda timeout: waits.append(timeout) or real(timeout)
    scripted_clock(monkeypatch, [0.0, 0.1, 0.2, (0.3, lambda: g.send("close"))], 0.4)
    g.loop()
    # a tick written: look at the pipe again at once; nothing: wait up to _IDLE_S on it
    assert waits == [0.0, 0.0, wp._IDLE_S, 0.0, wp._IDLE_S, 0.0] and wp._IDLE_S == 0.02


def test_after_a_failure_the_loop_still_waits_on_the_pipe_until_close(tmp_path, monkeypatch):
    g = Rig(tmp_path, flush_interval_s=10.0)
    g.w._stop_logging(OSError(errno.ENOSPC, "No space left on device"))
    g.tick(1.0, timing=(0.001, 0.0002, 0))          # never taken
    waits = []
    real = g.w._read_pipe
    g.w._read_pipe = lambda timeout: waits.append(timeout) or real(timeout)
    scripted_clock(monkeypatch, [0.0, 0.1, (0.2, lambda: g.send("close"))], 0.3)
    g.loop()
    assert waits == [0.0, wp._IDLE_S, 0.0, wp._IDLE_S, 0.0]     # no busy loop while failed


def test_ticks_of_every_shape_in_one_log_each_decode_as_their_own(tmp_path):
    g = Rig(tmp_path, n_slots=16)
    g.send("str", 1, "path")
    g.send("str", 2, "rates")
    g.send("str", 3, "actuator")
    sp = ((0.0, 0.0, 0.0, 50.0), (1.0, 2.0, 3.0), None, 1)
    ax = (0.5,) * 8
    g.tick(1.0, state=STATE, setpoint=sp)
    g.tick(2.0, setpoint=sp)                            # the same setpoint, without the state
    g.tick(3.0, axes={0: ax})
    g.tick(4.0, axes={1: ax})                           # another axis
    g.tick(5.0, command=((0.1,) * 8, 2))
    g.tick(6.0, command=((0.1,) * 8, 3))                # another mode length
    g.tick(7.0, motors=(0.25,) * 4)
    g.tick(8.0, motors=(0.25,) * 6)                     # more motors
    reports = g.run()
    ticks = [m for _, m in open_log(g.path).messages("/tick")]
    assert reports[-1][1]["encode_errors"] == 0 and len(ticks) == 8
    assert ticks[0]["state"] is not None and ticks[1]["state"] is None
    assert ticks[0]["setpoint"]["pos_ned_d"] == ticks[1]["setpoint"]["pos_ned_d"] == {"x": 1.0, "y": 2.0, "z": 3.0}
    assert [a for a in ("roll", "pitch", "yaw") if ticks[2]["axes"][a]] == ["roll"]
    assert [a for a in ("roll", "pitch", "yaw") if ticks[3]["axes"][a]] == ["pitch"]
    assert [ticks[4]["command"]["mode"], ticks[5]["command"]["mode"]] == ["rates", "actuator"]
    assert [len(ticks[6]["motors"]["outputs"]), len(ticks[7]["motors"]["outputs"])] == [4, 6]


def test_chunk_frames_ask_a_reader_for_a_1_mib_window_at_most():
    # a chunk closes once it passes CHUNK_SIZE_BYTES = 1 MiB: a larger window would buy little,
    # and a reader on a small computer allocates no more than 1 MiB for any frame
    data = bytes(range(256)) * 6250 + os.urandom(100_000)          # 1.7 MB
    frame = wp._ChunkCompressor().compress(data)
    assert zstandard.get_frame_parameters(frame).window_size == 1 << 20
    assert zstandard.ZstdDecompressor().decompress(frame, max_output_size=len(data)) == data
