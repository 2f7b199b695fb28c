"""Flight-log reader: bad files give FlightLogError naming the file; cut files read back."""
import struct

import numpy as np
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


# --------------------------------------------------------- the FlightLog API on hand-made files
# Files written here with mcap's own Writer and the tick schema (schemas.py), values chosen exact
# in float32, so every expected number below is the one written.
def _tick_log(p, ticks, *, compression=None):
    """ticks: [(log_time_ns, {Tick field: sub-message dict})] written in this order."""
    from google.protobuf.json_format import ParseDict
    from mcap.writer import CompressionType

    from companion.flightlog.protobuf_dict import message_class
    from companion.flightlog.schemas import TICK_SCHEMA, tick_schema_bytes
    Tick = message_class(TICK_SCHEMA, tick_schema_bytes())
    with open(p, "wb") as f:
        w = Writer(f, compression=compression or CompressionType.ZSTD)
        w.start()
        sid = w.register_schema(TICK_SCHEMA, "protobuf", tick_schema_bytes())
        cid = w.register_channel("/tick", "protobuf", sid)
        for t_ns, fields in ticks:
            w.add_message(cid, log_time=t_ns, publish_time=t_ns,
                          data=ParseDict(fields, Tick()).SerializeToString())
        w.finish()
    return p


_SP = {"roll_d": 0.25, "pitch_d": -0.5, "yaw_d": 1.0, "thrust_n": 12.5, "phase": "hover"}
_CMD = {"torque_nm": {"roll": 0.5, "pitch": -0.25, "yaw": 0.125}, "mode": "torque"}
_AX = {"roll": {"z1": 0.75, "u": 2.0}, "pitch": {"z1": -0.75}}


def test_tick_streams_in_time_order_with_what_a_tick_does_not_store_put_back(tmp_path):
    # written out of time order: the reader sorts by log time (the 3 s tick's bytes sort first)
    p = _tick_log(tmp_path / "t.mcap", [
        (3_000_000_000, {"setpoint": _SP, "command": _CMD, "axes": _AX,
                         "motors": {"outputs": [0.5, 0.25]}}),
        (1_000_000_000, {"axes": {"roll": {"z1": 0.5}}, "motors": {"outputs": [1.0, 0.5, 0.25, 0.0]},
                         "timing": {"period_s": 0.5, "missed": 3}}),
        (2_000_000_000, {"command": _CMD, "setpoint": {**_SP, "phase": "path"}}),
    ])
    log = open_log(p)
    assert log.topics() == ["/vehicle/state", "/setpoint", "/control/axes", "/command", "/motors",
                            "/timing", "/tick"]
    assert log.mcap_topics() == ["/tick"]
    assert log.count("/tick") == 3 and log.count("/setpoint") == 2 and log.count("/timing") == 1
    assert log.count("/vehicle/state") == 0
    ticks = list(log.messages("/tick"))
    assert [t for t, _ in ticks] == [1.0, 2.0, 3.0]
    # the 1 s tick: an axis, no setpoint, no command -> u_sat and x_d NaN
    roll1 = ticks[0][1]["axes"]["roll"]
    assert roll1["z1"] == 0.5 and np.isnan(roll1["u_sat"]) and np.isnan(roll1["x_d"])
    assert ticks[0][1]["axes"]["yaw"] is None
    # the 2 s tick: command.thrust_n is the setpoint's
    assert ticks[1][1]["command"]["thrust_n"] == 12.5
    # the 3 s tick: every axis's u_sat is the command's torque, x_d the setpoint's attitude
    ax = ticks[2][1]["axes"]
    assert (ax["roll"]["u_sat"], ax["roll"]["x_d"]) == (0.5, 0.25)
    assert (ax["pitch"]["u_sat"], ax["pitch"]["x_d"]) == (-0.25, -0.5)
    assert ax["roll"]["u"] == 2.0 and ax["yaw"] is None
    a = log.arrays("/control/axes", ["roll.z1", "roll.u_sat", "pitch.x_d", "yaw.z1"])
    assert a["t"].tolist() == [1.0, 3.0] and a["roll.z1"].tolist() == [0.5, 0.75]
    assert np.isnan(a["roll.u_sat"][0]) and a["roll.u_sat"][1] == 0.5
    assert np.isnan(a["pitch.x_d"][0]) and a["pitch.x_d"][1] == -0.5
    assert a["yaw.z1"].dtype == float and np.isnan(a["yaw.z1"]).all()
    m = log.arrays("/motors", ["outputs"])                 # a list field: 2-D, NaN padded
    assert m["outputs"].shape == (2, 4) and m["outputs"][0].tolist() == [1.0, 0.5, 0.25, 0.0]
    assert m["outputs"][1, :2].tolist() == [0.5, 0.25] and np.isnan(m["outputs"][1, 2:]).all()
    s = log.arrays("/setpoint", ["phase", "thrust_n"])     # a string field: an object array
    assert s["phase"].dtype == object and s["phase"].tolist() == ["path", "hover"]
    assert s["thrust_n"].tolist() == [12.5, 12.5]
    c = log.arrays("/command", ["thrust_n", "torque_nm.yaw"])
    assert c["thrust_n"].tolist() == [12.5, 12.5] and c["torque_nm.yaw"].tolist() == [0.125, 0.125]
    tm = log.arrays("/timing", ["period_s", "missed", "compute_s"])
    assert tm["period_s"].tolist() == [0.5] and tm["missed"].tolist() == [3.0]
    assert tm["compute_s"].tolist() == [0.0]               # proto3: an unset float reads 0
    # a known stream this file does not have: empty, not an error
    assert list(log.messages("/vehicle/pose")) == [] and log.count("/vehicle/pose") == 0
    assert log.arrays("/vehicle/pose", ["pose.position.x"])["t"].shape == (0,)


def test_a_command_without_a_setpoint_has_nan_thrust(tmp_path):
    p = _tick_log(tmp_path / "c.mcap", [(1_000_000_000, {"command": _CMD, "axes": _AX})])
    log = open_log(p)
    assert log.start_s == 1.0 and log.complete and log.problem is None
    (t, m), = log.messages("/tick")
    assert np.isnan(m["command"]["thrust_n"])
    assert m["axes"]["roll"]["u_sat"] == 0.5 and np.isnan(m["axes"]["roll"]["x_d"])


def _mcap(p, schema, topic, encoding, messages=(), channel_id=None, **writer_kw):
    """One channel (``schema`` = (name, encoding, data), or None for schema id 0) and its
    messages [(log_time_ns, bytes)] in this order, written with mcap's own Writer;
    ``channel_id`` sends the messages on another (unregistered) channel id."""
    with open(p, "wb") as f:
        w = Writer(f, **writer_kw)
        w.start()
        sid = w.register_schema(*schema) if schema else 0
        cid = w.register_channel(topic, encoding, sid)
        for t_ns, data in messages:
            w.add_message(channel_id or cid, log_time=t_ns, publish_time=t_ns, data=data)
        w.finish()
    return p


def _json_log(p, messages, topic="/vehicle/state", schema="frbfnn.VehicleState", **writer_kw):
    """The old one-topic-per-stream JSON layout: messages [(log_time_ns, bytes)] in this order."""
    return _mcap(p, (schema, "jsonschema", b"{}"), topic, "json", messages, **writer_kw)


def test_a_json_log_reads_in_time_order_keeping_file_order_at_equal_times(tmp_path):
    p = _json_log(tmp_path / "j.mcap", [(2_000_000_000, b'{"a": 1}'), (1_000_000_000, b'{"a": 2}'),
                                        (2_000_000_000, b'{"a": 0}')])
    log = open_log(p)
    assert log.topics() == ["/vehicle/state"] and log.count("/vehicle/state") == 3
    assert list(log.messages("/vehicle/state")) == [(1.0, {"a": 2}), (2.0, {"a": 1}), (2.0, {"a": 0})]
    assert log.arrays("/vehicle/state", ["a"])["a"].tolist() == [2.0, 1.0, 0.0]
    assert "3 messages" in repr(log) and "complete=True" in repr(log)


def test_a_bad_json_message_is_counted_and_named_with_its_topic_and_time_when_read(tmp_path):
    p = _json_log(tmp_path / "bad.mcap", [(1_500_000_000, b"{not json")])
    log = open_log(p)
    assert log.count("/vehicle/state") == 1        # counting does not decode
    with pytest.raises(FlightLogError, match=r"bad\.mcap: /vehicle/state message at t=1\.500 s is not JSON"):
        list(log.messages("/vehicle/state"))
    p = _json_log(tmp_path / "arr.mcap", [(2_000_000_000, b"[1, 2]")])
    with pytest.raises(FlightLogError, match=r"/vehicle/state message at t=2\.000 s is not an object"):
        list(open_log(p).messages("/vehicle/state"))


def test_a_tick_schema_that_is_not_a_file_descriptor_set_is_named(tmp_path):
    p = _mcap(tmp_path / "s.mcap", ("frbfnn.Tick", "protobuf", b"\x0a\x03abc"), "/tick", "protobuf")
    with pytest.raises(FlightLogError, match=r"s\.mcap: schema 'frbfnn\.Tick' of '/tick' is not a "
                                             r"protobuf FileDescriptorSet"):
        open_log(p)


def _scan(p, topics=None, raw=False):
    from companion.flightlog.reader import scan_log
    got = []
    info = scan_log(p, lambda topic, t_ns, m: got.append((topic, t_ns, m)), topics, raw=raw)
    return got, info


def test_scan_log_streams_only_the_asked_streams_in_file_order(tmp_path):
    p = _tick_log(tmp_path / "s.mcap", [
        (2_000_000_000, {"setpoint": _SP, "command": _CMD, "axes": _AX}),
        (1_000_000_000, {"timing": {"period_s": 0.5}, "command": _CMD}),
    ])
    got, info = _scan(p, ["/setpoint"])
    assert [(t, topic, m["thrust_n"], m["phase"]) for topic, t, m in got] == \
        [(2_000_000_000, "/setpoint", 12.5, "hover")]
    assert info.complete and info.counts == {"/tick": 2} and list(info.channels) == ["/tick"]
    got, _ = _scan(p, ["/control/axes", "/command"])            # axes need setpoint and command
    assert [(topic, t) for topic, t, _ in got] == [("/control/axes", 2_000_000_000), ("/command", 2_000_000_000),
                                                   ("/command", 1_000_000_000)]
    assert got[0][2]["roll"]["u_sat"] == 0.5 and got[0][2]["roll"]["x_d"] == 0.25
    assert got[1][2]["thrust_n"] == 12.5 and np.isnan(got[2][2]["thrust_n"])
    got, _ = _scan(p, ["/command"])                               # command needs the setpoint
    assert [m["thrust_n"] for _, _, m in got][0] == 12.5
    got, _ = _scan(p)                                              # everything: streams, then /tick
    assert [topic for topic, _, _ in got] == ["/setpoint", "/control/axes", "/command", "/tick",
                                              "/command", "/timing", "/tick"]
    got, _ = _scan(p, ["/tick"])
    assert [(topic, t) for topic, t, _ in got] == [("/tick", 2_000_000_000), ("/tick", 1_000_000_000)]
    assert got[0][2]["axes"]["pitch"]["u_sat"] == -0.25
    got, _ = _scan(p, ["/motors"])                                 # a stream no tick has
    assert got == []
    got, _ = _scan(p, ["/tick"], raw=True)                         # undecoded bytes
    assert [(topic, t) for topic, t, _ in got] == [("/tick", 2_000_000_000), ("/tick", 1_000_000_000)]
    assert all(isinstance(m, bytes) for _, _, m in got)
    assert _scan(p, ["/events"], raw=True)[0] == []


def test_scan_log_json_topics(tmp_path):
    p = _json_log(tmp_path / "j.mcap", [(2_000_000_000, b'{"a": 1}'), (1_000_000_000, b'{"a": 2}')])
    assert _scan(p, ["/vehicle/state"])[0] == [("/vehicle/state", 2_000_000_000, {"a": 1}),
                                              ("/vehicle/state", 1_000_000_000, {"a": 2})]
    assert _scan(p, ["/setpoint"])[0] == []
    got, info = _scan(p, ["/setpoint"])
    assert info.counts == {"/vehicle/state": 2}                   # counted, not decoded


def test_a_tick_that_does_not_decode_names_its_time(tmp_path):
    from companion.flightlog.schemas import TICK_SCHEMA, tick_schema_bytes
    p = _mcap(tmp_path / "b.mcap", (TICK_SCHEMA, "protobuf", tick_schema_bytes()), "/tick", "protobuf",
              [(1_500_000_000, b"\x0a\x05ab")])
    with pytest.raises(FlightLogError, match=r"b\.mcap: /tick message at t=1\.500 s does not decode as "
                                             r"frbfnn\.Tick"):
        list(open_log(p).messages("/tick"))


@pytest.mark.parametrize("compression", ["NONE", "LZ4", "ZSTD"])
def test_every_chunk_compression_mcap_writes_reads_back(tmp_path, compression):
    from mcap.writer import CompressionType
    p = _tick_log(tmp_path / "c.mcap", [(1_000_000_000, {"setpoint": _SP})],
                  compression=getattr(CompressionType, compression))
    chunk = p.read_bytes().index(b"\x06")                          # the chunk record names it
    assert (compression.lower() if compression != "NONE" else "").encode() in p.read_bytes()[chunk:chunk + 80]
    assert [m["thrust_n"] for _, m in open_log(p).messages("/setpoint")] == [12.5]


def test_our_topic_without_a_schema_and_a_schema_of_the_wrong_encoding_are_named(tmp_path):
    p = _mcap(tmp_path / "n.mcap", None, "/tick", "protobuf")                  # schema id 0: no schema
    with pytest.raises(FlightLogError, match=r"n\.mcap: topic '/tick' has schema '\(none\)', "
                                             r"expected 'frbfnn\.Tick'"):
        open_log(p)
    p = _mcap(tmp_path / "e.mcap", ("Free", "protobuf", b""), "/free", "json")
    with pytest.raises(FlightLogError, match=r"e\.mcap: schema 'Free' has encoding 'protobuf', "
                                             r"expected 'jsonschema'"):
        open_log(p)


def test_a_topic_of_someone_else_without_a_schema_reads(tmp_path):
    p = _mcap(tmp_path / "o.mcap", None, "/theirs", "json", [(5, b'{"k": "v"}')])
    log = open_log(p)
    assert log.complete and list(log.messages("/theirs")) == [(5e-9, {"k": "v"})]


def _records(data: bytes):
    """(offset, opcode, length) of each top-level record after the magic."""
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, n))
        pos += 9 + n
    return out


def test_unchunked_messages_read_and_one_on_an_unknown_channel_is_named(tmp_path):
    p = _json_log(tmp_path / "u.mcap", [(2_000_000_000, b'{"a": 1}'), (3_000_000_000, b'{"a": 2}')],
                  use_chunking=False)
    log = open_log(p)
    assert log.complete and list(log.messages("/vehicle/state")) == [(2.0, {"a": 1}), (3.0, {"a": 2})]
    data = p.read_bytes()
    (pos, _, _), = [r for r in _records(data) if r[1] == 0x05][-1:]      # the last message record
    bad = bytearray(data)
    struct.pack_into("<H", bad, pos + 9, 7)                              # its channel id -> 7
    p.write_bytes(bytes(bad))
    with pytest.raises(FlightLogError, match=rf"u\.mcap: message at byte {pos} on unknown channel 7$"):
        open_log(p)
    short = bytes(data[:pos]) + bytes([0x05]) + struct.pack("<Q", 5) + b"\x01\x00\x00\x00\x00"
    p.write_bytes(short + data[pos:][9 + struct.unpack_from("<Q", data, pos + 1)[0]:])
    with pytest.raises(FlightLogError, match=rf"u\.mcap: corrupt message at byte {pos}: "):
        open_log(p)


def test_a_chunked_message_on_an_unknown_channel_names_its_chunk(tmp_path):
    p = _mcap(tmp_path / "c.mcap", ("S", "jsonschema", b"{}"), "/x", "json", [(1, b"{}")], channel_id=42)
    chunk = [r for r in _records(p.read_bytes()) if r[1] == 0x06][0][0]
    with pytest.raises(FlightLogError, match=rf"c\.mcap: message at byte {chunk} on unknown channel 42$"):
        open_log(p)


@pytest.mark.parametrize("keep", [0, 4, 20])
def test_a_file_that_ends_in_or_before_its_header_record_is_an_error(good_log, tmp_path, keep):
    p = tmp_path / "h.mcap"
    p.write_bytes(good_log.read_bytes()[: 8 + keep])     # the magic; + part of the record head; + part of the header
    with pytest.raises(FlightLogError, match=rf"h\.mcap: truncated: file ends inside the MCAP header \({8 + keep} bytes\)"):
        open_log(p)


def test_a_channel_without_messages_counts_zero_and_a_numeric_field_is_float(tmp_path):
    p = _json_log(tmp_path / "e.mcap", [])
    log = open_log(p)
    assert log.count("/vehicle/state") == 0 and list(log.messages("/vehicle/state")) == []
    assert log.arrays("/vehicle/state", ["a"])["a"].shape == (0,) and log.start_s == 0.0
    p = _json_log(tmp_path / "i.mcap", [(1, b'{"n": 3, "ok": true}'), (2, b'{"n": null, "ok": false}')])
    a = open_log(p).arrays("/vehicle/state", ["n", "ok"])
    assert a["n"].dtype == float and a["n"][0] == 3.0 and np.isnan(a["n"][1])
    assert a["ok"].dtype == float and a["ok"].tolist() == [1.0, 0.0]     # JSON booleans: 1.0 / 0.0


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/mem"), reason="Linux /proc")
def test_a_read_error_after_opening_is_named():
    # /proc/self/mem opens but reading offset 0 fails (EIO)
    with pytest.raises(FlightLogError, match=r"^/proc/self/mem: cannot read: Input/output error$"):
        open_log("/proc/self/mem")
