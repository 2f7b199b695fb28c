"""Logs that survive: `companion logs recover` rewrites a truncated MCAP as a clean, indexed one;
a full disk mid-flight stops the log (one warning, an attempt at an ERROR event) while the control
loop goes on; an unwritable log directory stops a flight before anything starts."""
import errno
import io
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from companion.flightlog import FlightLogError, FlightLogWriter, open_log
from companion.flightlog.recover import recover_log
from conftest import FakeLink, sample

from companion.config import build_control_params, parse_config
from companion.control import Mission, PositionController, make_attitude_controller
from companion.loop import FlightLoop

ATTACH = {"config.yaml": b"controller: adrc\n"}


def write_log(path: Path, n: int = 6000, flush_s: float = 0.02) -> None:
    """A complete log: n state samples (4 ms apart) with timing, events, many chunks."""
    w = FlightLogWriter(path, {"run": {"scenario": "recover"}}, ATTACH, flush_interval_s=flush_s)
    for i in range(n):
        t = i * 0.004
        w.vehicle_state(t, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (0, 0, 0))
        w.timing(t, 0.004, 0.0001, 0)
        if i % 500 == 0:
            w.event(t, "INFO", f"sample {i}")
            time.sleep(0.03)            # let flushes cut chunks
    w.close()


def summary_of(path: Path):
    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        return s, {m.name: dict(m.metadata) for m in r.iter_metadata()}, \
            {a.name: bytes(a.data) for a in r.iter_attachments()}


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("recover") / "full.mcap"
    write_log(p)
    return p


def chunk_cuts(path: Path):
    s, _, _ = summary_of(path)
    ci = s.chunk_indexes
    assert len(ci) >= 4
    c = ci[len(ci) // 2]
    return {"inside a chunk": c.chunk_start_offset + c.chunk_length // 2,
            "after a chunk": c.chunk_start_offset + c.chunk_length + 5,
            "two thirds": path.stat().st_size * 2 // 3}


@pytest.mark.parametrize("where", ["inside a chunk", "after a chunk", "two thirds"])
def test_recover_rewrites_a_cut_log_as_a_clean_indexed_mcap(full_log, tmp_path, where):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full_log.read_bytes()[:chunk_cuts(full_log)[where]])
    truncated = open_log(cut)
    assert not truncated.complete
    out = tmp_path / "rec.mcap"
    rec = recover_log(cut, out)

    s, meta, att = summary_of(out)              # the seeking reader needs the summary: it is there
    assert s is not None and s.statistics is not None and s.chunk_indexes
    assert s.statistics.message_count == rec.messages > 0
    assert {c.topic for c in s.channels.values()} == set(truncated.mcap_topics())
    assert {sc.name for sc in s.schemas.values()} >= {"frbfnn.Tick", "foxglove.Log"}
    assert meta["run"] == {"scenario": "recover"} and "wall_time" in meta
    assert meta["recovery"]["source_complete"] == "false"
    assert att == ATTACH
    back = open_log(out)
    assert back.complete and back.problem is None
    for topic in truncated.topics():                # every message that survived, no more
        assert [m for m in back.messages(topic)] == [m for m in truncated.messages(topic)], topic
    for topic in truncated.mcap_topics():
        assert rec.counts[topic] == truncated.count(topic)
    t = [t for topic in truncated.topics() for t, _ in truncated.messages(topic)]
    assert rec.last_s == pytest.approx(max(t), abs=1e-6)
    assert rec.last_seen_s >= rec.last_s and 0.5 < rec.share <= 1.0


def test_recover_of_a_complete_log_keeps_everything(full_log, tmp_path):
    rec = recover_log(full_log, tmp_path / "same.mcap")
    assert rec.complete and rec.share == 1.0
    assert rec.counts["/tick"] == 6000 and rec.counts["/events"] == 12


def test_recover_refuses_what_is_not_mcap_and_its_own_input(full_log, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(FlightLogError, match="not an MCAP file"):
        recover_log(bad, tmp_path / "x.mcap")
    with pytest.raises(FlightLogError, match="input file"):
        recover_log(full_log, full_log)
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.mcap.part").exists()


def test_logs_recover_cli_one_line_errors(tmp_path):
    from companion.cli import main
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 40)
    for argv, text in ((["logs", "recover", str(bad), str(tmp_path / "o.mcap")], "not an MCAP file"),
                       (["logs", "recover", str(tmp_path / "none.mcap"), str(tmp_path / "o.mcap")],
                        "cannot read"),
                       (["logs", "recover", str(bad), str(bad)], "already exists")):
        err = io.StringIO()
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(sys, "stderr", err)
            assert main(argv) == 2
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and text in lines[0], err.getvalue()


# ------------------------------------------------------------------------------- full disk
class DiskFullAfter(io.RawIOBase):
    """A file that takes `budget` bytes, then fails every write with ENOSPC (as a full disk)."""

    def __init__(self, budget: int):
        self.budget, self.written, self.failures = budget, 0, 0

    def writable(self):
        return True

    def tell(self):                 # the mcap writer asks where it is (for its indexes)
        return self.written

    def write(self, b):
        if self.written + len(b) > self.budget:
            self.failures += 1
            raise OSError(errno.ENOSPC, "No space left on device")
        self.written += len(b)
        return len(b)


def test_disk_full_stops_the_log_once_and_the_loop_keeps_stepping():
    f = DiskFullAfter(60_000)                            # the header fits, the flight does not
    said = []
    writer = FlightLogWriter("disk-full.mcap", {"run": {"scenario": "full"}}, fileobj=f,
                             flush_interval_s=0.01, on_error=said.append)
    cfg = parse_config({}, {"controller.name": "adrc", "loop.rate_hz": 250})
    p = build_control_params(cfg)
    link = FakeLink()
    loop = FlightLoop(link, make_attitude_controller("adrc", p), PositionController(p),
                      Mission.hover_step(), writer, cfg)
    n = 4000
    for i in range(1, n + 1):                            # 16 s of vehicle time at 250 Hz
        loop.step(sample(i, 1000 + 4 * i))
        if i % 250 == 0:
            time.sleep(0.02)                             # let the writer process flush
    deadline = time.monotonic() + 5
    while not writer.failed and time.monotonic() < deadline:
        time.sleep(0.01)
    # the file was written (and failed) in the writer process: its copy of f counted the failures
    assert writer.failed and isinstance(writer.error, OSError)
    assert writer.error.errno == errno.ENOSPC
    assert len(said) == 1 and "No space left on device" in said[0] and "control continues" in said[0]
    assert loop.steps == n and len(link.sent) >= n      # control went on: every step sent a setpoint
    loop.step(sample(n + 1, 1000 + 4 * (n + 1)))         # logging calls are now no-ops
    with pytest.raises(FlightLogError, match="No space left"):
        writer.close()


def test_an_unwritable_log_directory_is_refused_before_anything_flies(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for cmd in (["sitl", "--mission", "hover-step", "--scenario", "hover"],
                ["fly", "--connect", "udpin:127.0.0.1:9"]):
        t0 = time.monotonic()
        p = subprocess.run([sys.executable, "-m", "companion", *cmd, "--log-dir", str(blocker / "logs")],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stdout + p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "log directory" in lines[0] and "not writable" in lines[0], p.stderr
        assert "Traceback" not in p.stderr and p.stdout == ""
        assert time.monotonic() - t0 < 20          # refused at once, no plant, no connect wait


# ------------------------------------------------------------------ a real flight, kill -9
def test_kill_9_of_a_real_flight_then_recover(tmp_path):
    """`companion sitl` flies against its plant (real processes, UDP); SIGKILL mid-flight; the
    plant stops (--parent-pid) and prints how far it simulated; `companion logs recover` keeps
    all but about the last flush interval of that."""
    comp = subprocess.Popen([sys.executable, "-m", "companion", "sitl", "--mission", "paper",
                             "--scenario", "hover", "--rate-hz", "250", "--log-dir", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end and not list(tmp_path.glob("*.mcap")):
            time.sleep(0.05)
        assert list(tmp_path.glob("*.mcap")), "flight did not start"
        time.sleep(6.0)                                  # mid-flight (the paper mission is ~92 s)
    finally:
        comp.send_signal(signal.SIGKILL)
        comp.wait(10)
    log = next(tmp_path.glob("*.mcap"))
    plant_txt = log.with_suffix(".plant.txt")
    end = time.monotonic() + 10
    while time.monotonic() < end and "simulated" not in plant_txt.read_text():
        time.sleep(0.1)                                  # the plant notices and prints its time
    sim_s = float(re.search(r"simulated ([0-9.]+) s", plant_txt.read_text()).group(1))
    out = tmp_path / "recovered.mcap"
    p = subprocess.run([sys.executable, "-m", "companion", "logs", "recover", str(log), str(out)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stdout + p.stderr
    print(p.stdout, f"plant simulated {sim_s:.3f} s")
    back = open_log(out)
    assert back.complete and back.count("/vehicle/state") > 0 and back.count("/command") > 0
    kept_s = max(t for t, _ in back.messages("/vehicle/state"))
    assert sim_s > 3.0
    assert kept_s <= sim_s + 0.01
    # lost: the chunk in progress (128 KiB, < 1 vehicle s here; flushed at least every 1 s wall)
    # and the plant's 0.2 s parent poll, in vehicle s at lockstep speed (several x real time)
    assert sim_s - kept_s < 3.0, (kept_s, sim_s)
    print(f"recovered share of the killed flight: {kept_s:.3f} / {sim_s:.3f} vehicle s "
          f"= {100 * kept_s / sim_s:.1f} %")
    assert re.search(r"kept \d+ messages, [0-9.]+ s of vehicle time", p.stdout)
    s, meta, att = summary_of(out)
    assert s.chunk_indexes and "config.yaml" in att and meta["run"]["scenario"] == "hover"


# ------------------------------------------------------------ hand-made files, exact accounting
from companion.flightlog.recover import Recovery  # noqa: E402


def test_recovery_accounting_and_summary_by_hand():
    r = Recovery(Path("in.mcap"), Path("out.mcap"), problem="no footer: x", counts={"/tick": 3, "/events": 1},
                 first_s=1.0, last_s=3.5, last_seen_s=6.0, schemas=2, channels=2, metadata=1, attachments=0)
    assert (r.messages, r.kept_s, r.seen_s, r.share) == (4, 2.5, 5.0, 0.5)
    assert r.summary().splitlines() == [
        "recovered in.mcap -> out.mcap",
        "source: no footer: x",
        "kept 4 messages, 2.500 s of vehicle time (t = 1.000 .. 3.500 s) of the 5.000 s the source "
        "shows (to t = 6.000 s): 50.0 %",
        "schemas 2, channels 2, metadata records 1, attachments 0",
        "  /tick                   3 messages",
        "  /events                 1 messages"]
    empty = Recovery(Path("a"), Path("b"), complete=True)
    assert (empty.messages, empty.kept_s, empty.seen_s, empty.share) == (0, 0.0, 0.0, 1.0)
    assert empty.summary().splitlines()[1:3] == [
        "source: complete (had its footer)",
        "kept 0 messages, 0.000 s of vehicle time (t = 0.000 .. 0.000 s) of the 0.000 s the source "
        "shows (to t = 0.000 s): 100.0 %"]
    one = Recovery(Path("a"), Path("b"), first_s=2.0, last_s=2.0, last_seen_s=2.0)
    assert one.share == 1.0                                    # one instant kept of one seen


def _three_chunks(p):
    """Header, schema, channel, metadata, an attachment, then three one-message chunks (the
    messages at 1, 2, 3 s, uncompressed), then the summary and footer."""
    from mcap.writer import CompressionType
    with open(p, "wb") as f:
        w = Writer(f, chunk_size=1, compression=CompressionType.NONE)
        w.start(profile="frbfnn", library="hand")
        sid = w.register_schema("S", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid, {"k": "v"})
        w.add_metadata("run", {"scenario": "hand"})
        w.add_attachment(create_time=5, log_time=6, name="a.txt", media_type="text/plain", data=b"hi")
        for i in (1, 2, 3):
            w.add_message(cid, log_time=i * 1_000_000_000, data=b'{"i": %d}' % i,
                          publish_time=i * 1_000_000_000, sequence=i)
        w.finish()
    data = p.read_bytes()
    chunks, pos = [], 8
    while pos < len(data) - 8:
        op, n = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append((pos, 9 + n))
        pos += 9 + n
    assert len(chunks) == 3
    return data, chunks


def test_a_log_cut_inside_its_last_chunk_keeps_two_and_sees_three_seconds(tmp_path):
    data, chunks = _three_chunks(tmp_path / "full.mcap")
    start, length = chunks[2]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:start + length - 5])                  # inside the third chunk's data
    out = tmp_path / "out.mcap"
    rec = recover_log(cut, out)
    assert not rec.complete and rec.problem == (
        f"truncated: file ends inside a record (opcode 0x06) at byte {start} of {start + length - 5}")
    assert rec.counts == {"/x": 2} and (rec.first_s, rec.last_s, rec.last_seen_s) == (1.0, 2.0, 3.0)
    assert rec.share == 0.5 and (rec.schemas, rec.channels, rec.metadata, rec.attachments) == (1, 1, 1, 1)
    assert not (tmp_path / "out.mcap.part").exists()
    s, meta, att = summary_of(out)
    assert meta["recovery"] == {"source": str(cut), "source_complete": "false", "source_problem": rec.problem,
                                "messages_kept": "2", "last_kept_s": "2.000000", "last_seen_s": "3.000000"}
    assert meta["run"] == {"scenario": "hand"} and att == {"a.txt": b"hi"}
    with open(out, "rb") as f:
        r = make_reader(f)
        h = r.get_header()
        assert (h.profile, h.library) == ("frbfnn", "hand")          # the source's header kept
        msgs = [(m.log_time, m.publish_time, m.sequence, bytes(m.data), c.topic, dict(c.metadata))
                for _, c, m in r.iter_messages()]
        att_rec = next(r.iter_attachments())
    assert msgs == [(1_000_000_000, 1_000_000_000, 1, b'{"i": 1}', "/x", {"k": "v"}),
                    (2_000_000_000, 2_000_000_000, 2, b'{"i": 2}', "/x", {"k": "v"})]
    assert (att_rec.create_time, att_rec.log_time, att_rec.media_type) == (5, 6, "text/plain")
    assert s.schemas[1].name == "S" and s.schemas[1].encoding == "jsonschema"


def test_a_cut_in_a_chunks_fixed_fields_or_a_record_header(tmp_path):
    data, chunks = _three_chunks(tmp_path / "full.mcap")
    start, _ = chunks[2]
    for keep, problem in ((9 + 10, f"truncated: file ends inside a record (opcode 0x06) at byte {start} of "
                                   f"{start + 19}"),
                          (4, f"truncated: file ends inside a record header at byte {start} of {start + 4}")):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:start + keep])
        out = tmp_path / f"out{keep}.mcap"
        rec = recover_log(cut, out)
        assert rec.problem == problem and rec.counts == {"/x": 2}
        assert rec.last_seen_s == 2.0                             # the third chunk's end time is lost
    cut.write_bytes(data[:start])
    rec = recover_log(cut, tmp_path / "out_end.mcap")
    assert rec.problem == f"no footer: the writer did not finish (crashed?); read all {start} bytes"


def test_a_corrupt_chunk_keeps_what_came_before(tmp_path):
    data, chunks = _three_chunks(tmp_path / "full.mcap")
    start, length = chunks[1]
    bad = bytearray(data)
    i = bad.index(b'{"i": 2}')
    bad[i + 6] = ord("7")                                        # the chunk's CRC no longer matches
    p = tmp_path / "bad.mcap"
    p.write_bytes(bytes(bad))
    rec = recover_log(p, tmp_path / "out.mcap")
    assert rec.problem.startswith(f"corrupt record (opcode 0x06) at byte {start} of {len(data)}: ")
    assert rec.problem.endswith("; kept what came before") and rec.counts == {"/x": 1}
    assert (rec.last_s, rec.last_seen_s) == (1.0, 1.0)


def test_a_complete_hand_made_log_and_an_unwritable_output(tmp_path):
    data, _ = _three_chunks(tmp_path / "full.mcap")
    rec = recover_log(tmp_path / "full.mcap", tmp_path / "copy.mcap")
    assert rec.complete and rec.problem == "" and rec.counts == {"/x": 3} and rec.share == 1.0
    assert summary_of(tmp_path / "copy.mcap")[1]["recovery"]["source_complete"] == "true"
    with pytest.raises(FlightLogError, match=r"nodir/o\.mcap: cannot write: No such file or directory"):
        recover_log(tmp_path / "full.mcap", tmp_path / "nodir" / "o.mcap")
    with pytest.raises(FlightLogError, match=r"none\.mcap: cannot read: No such file or directory"):
        recover_log(tmp_path / "none.mcap", tmp_path / "o.mcap")
    header_only = tmp_path / "h.mcap"
    header_only.write_bytes(data[:8])
    rec = recover_log(header_only, tmp_path / "h_out.mcap")
    assert rec.counts == {} and rec.last_seen_s is None and open_log(tmp_path / "h_out.mcap").complete


def test_unchunked_records_and_a_channel_whose_schema_never_arrived(tmp_path):
    p = tmp_path / "u.mcap"
    with open(p, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start()
        sid = w.register_schema("S", "jsonschema", b"{}")
        a = w.register_channel("/a", "json", sid)
        b = w.register_channel("/b", "json", sid + 7)            # a schema id with no schema record
        c = w.register_channel("/c", "json", 0)                  # no schema
        for i, ch in enumerate((a, b, c, a)):
            w.add_message(ch, log_time=(i + 1) * 1_000_000_000, data=b"{}", publish_time=0, sequence=i)
        w.finish()
    rec = recover_log(p, tmp_path / "o.mcap")
    assert rec.complete and rec.counts == {"/a": 2, "/b": 1, "/c": 1} and (rec.first_s, rec.last_s) == (1.0, 4.0)
    assert (rec.schemas, rec.channels) == (1, 3)
    with open(tmp_path / "o.mcap", "rb") as f:
        s = make_reader(f).get_summary()
    by_topic = {c.topic: c.schema_id for c in s.channels.values()}
    assert by_topic["/b"] == 0 and by_topic["/c"] == 0 and by_topic["/a"] != 0   # unknown schema -> none
    assert [m for m in open_log(tmp_path / "o.mcap").messages("/a")] == [(1.0, {}), (4.0, {})]


def test_a_failure_to_write_the_output_leaves_no_part_file(tmp_path, monkeypatch):
    import os as _os
    _three_chunks(tmp_path / "full.mcap")

    def no_rename(a, b):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(_os, "replace", no_rename)
    with pytest.raises(FlightLogError, match=r"o\.mcap: cannot write: No space left on device"):
        recover_log(tmp_path / "full.mcap", tmp_path / "o.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full.mcap"]
