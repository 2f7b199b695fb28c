"""Flight-log reader: bad files give FlightLogError naming the file; cut files read back."""
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import Writer

from companion.flightlog import FlightLogError, FlightLogWriter, open_log

MAGIC = b"\x89MCAP0\r\n"


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("logs") / "good.mcap"
    # tiny flush interval -> several chunks even in a short write
    w = FlightLogWriter(p, {"run": {"scenario": "s"}}, {"config.yaml": b"k: v\n"},
                        flush_interval_s=0.001)
    import time
    for i in range(300):
        t = i * 0.01
        w.vehicle_state(t, (1, 0, 0, 0), (0, 0, 0), (0, 0, -2), (0, 0, 0), (0, 0, 0))
        w.timing(t, 0.01, 0.001, 0)
        if i % 50 == 0:
            time.sleep(0.01)  # let the writer close a chunk
    w.close()
    return p


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_text("hello, this is not a flight log")
    with pytest.raises(FlightLogError, match=r"x\.mcap.*not an MCAP file"):
        open_log(p)


def test_missing_file(tmp_path):
    with pytest.raises(FlightLogError, match="nope.mcap: cannot read"):
        open_log(tmp_path / "nope.mcap")


def test_truncated_inside_magic(tmp_path):
    p = tmp_path / "t.mcap"
    p.write_bytes(MAGIC[:5])
    with pytest.raises(FlightLogError, match="truncated"):
        open_log(p)


def test_wrong_schema_on_our_topic(tmp_path):
    p = tmp_path / "w.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("geometry_msgs/Pose", "jsonschema", b"{}")
        w.register_channel("/vehicle/state", "json", sid)
        w.finish()
    with pytest.raises(FlightLogError, match=r"w\.mcap.*/vehicle/state.*geometry_msgs/Pose.*"
                                             r"frbfnn\.VehicleState"):
        open_log(p)


def test_wrong_message_encoding(tmp_path):
    p = tmp_path / "c.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foo", "ros2msg", b"int32 a")
        w.register_channel("/foo", "cdr", sid)
        w.finish()
    with pytest.raises(FlightLogError, match="'/foo' has message encoding 'cdr'"):
        open_log(p)


def test_corrupt_chunk_in_the_middle(good_log, tmp_path):
    data = bytearray(good_log.read_bytes())
    # find the first chunk record (opcode 0x06) after the header and flip bytes in its payload
    pos = 8
    while data[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    length = struct.unpack_from("<Q", data, pos + 1)[0]
    mid = pos + 9 + length - 20
    data[mid:mid + 8] = b"\xff" * 8
    p = tmp_path / "corrupt.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(FlightLogError, match=r"corrupt\.mcap: corrupt record"):
        open_log(p)


def test_unknown_topic_and_field(good_log):
    log = open_log(good_log)
    with pytest.raises(FlightLogError, match="no topic '/nope'"):
        list(log.messages("/nope"))
    with pytest.raises(FlightLogError, match="no field 'pos_ned.w'"):
        log.arrays("/vehicle/state", ["pos_ned.w"])
    assert list(log.messages("/setpoint")) == []   # ours, just not written in this log


def test_no_footer_reads_everything_written(good_log, tmp_path):
    data = good_log.read_bytes()
    # cut at the DataEnd record: all chunks are there, no summary/footer
    pos = 8
    while data[pos] != 0x0F:  # DataEnd
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:pos])
    log = open_log(p)
    assert not log.complete and "no footer" in log.problem
    assert log.count("/vehicle/state") == 300
    assert log.metadata["run"] == {"scenario": "s"} and log.attachments


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0))
def test_any_cut_is_a_clean_prefix_or_a_clear_error(good_log, tmp_path, frac):
    data = good_log.read_bytes()
    full = open_log(good_log)
    full_t = [t for t, _ in full.messages("/vehicle/state")]
    cut = int(frac * len(data))
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:cut])
    try:
        log = open_log(p)
    except FlightLogError as e:
        assert "cut.mcap" in str(e)
        header_end = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]
        assert cut < header_end  # only a cut inside the magic/header can be unreadable
        return
    if cut < len(data):
        assert not log.complete and log.problem
    t = [t for t, _ in log.messages("/vehicle/state")]
    assert t == full_t[: len(t)]                   # a prefix, in order, nothing invented


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(junk=st.binary(max_size=200), keep=st.integers(0, 40))
def test_garbage_after_the_header_never_crashes(good_log, tmp_path, junk, keep):
    head = good_log.read_bytes()[: 8 + keep]
    p = tmp_path / "junk.mcap"
    p.write_bytes(head + junk)
    try:
        log = open_log(p)
    except FlightLogError as e:
        assert "junk.mcap" in str(e)
    else:
        # complete exactly when there is no problem, and complete only with the closing magic
        assert log.complete == (log.problem is None)
        assert not log.complete or junk.endswith(MAGIC)
        assert log.count("/vehicle/state") == 0      # the header holds no messages


def _footer_record() -> bytes:
    # Footer: opcode 0x02, length 20: summary_start u64, summary_offset_start u64, crc u32
    return bytes([0x02]) + struct.pack("<Q", 20) + struct.pack("<QQI", 0, 0, 0)


def _header_only(good_log) -> bytes:
    data = good_log.read_bytes()
    return data[: 8 + 9 + struct.unpack_from("<Q", data, 9)[0]]


def test_footer_without_closing_magic_is_not_complete(good_log, tmp_path):
    p = tmp_path / "nomagic.mcap"
    p.write_bytes(_header_only(good_log) + _footer_record() + MAGIC[:4])
    log = open_log(p)
    assert not log.complete and "closing MCAP magic is missing" in log.problem
    p.write_bytes(_header_only(good_log) + _footer_record() + MAGIC)
    log = open_log(p)
    assert log.complete and log.problem is None


def test_a_complete_log_cut_in_its_last_4_bytes_is_not_complete(good_log, tmp_path):
    data = good_log.read_bytes()
    assert data.endswith(MAGIC) and open_log(good_log).complete
    p = tmp_path / "last4.mcap"
    p.write_bytes(data[:-4])
    log = open_log(p)
    assert not log.complete and "closing MCAP magic" in log.problem
    assert log.count("/vehicle/state") == 300       # every message still reads back


def test_chunk_crc_mismatch_is_a_corrupt_record(tmp_path):
    # Uncompressed chunk, so only the CRC can notice that a message byte changed.
    from mcap.writer import CompressionType
    p = tmp_path / "crc.mcap"
    with open(p, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b'{"a": 1234}')
        w.finish()
    assert open_log(p).count("/x") == 1
    data = bytearray(p.read_bytes())
    i = data.index(b'{"a": 1234}')
    data[i + 6] = ord("9")                           # still valid JSON, only the CRC differs
    p.write_bytes(bytes(data))
    with pytest.raises(FlightLogError, match=r"crc\.mcap: corrupt record.*CRC mismatch"):
        open_log(p)
