"""Each channel of a flight log decodes with the schema embedded in the file, as Foxglove would:
the summary (indexed reading), the Schema record's FileDescriptorSet in a fresh descriptor pool,
nothing of ours on the decoding side. And old JSON logs still read through the one reader."""
import math
import struct
from pathlib import Path

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, unknown_fields
from mcap.reader import make_reader

from companion.analysis import flight_metrics, review
from companion.flightlog import FlightLogWriter, open_log, run_metadata

FIXTURE = Path(__file__).parent / "data" / "flightlog_json_v1.mcap"   # the JSON writer's output


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def write(path, n=40):
    w = FlightLogWriter(path, run_metadata("scenario3", "frbfnn-adrc"), {"config.yaml": b"a: 1\n"},
                        display_rate_hz=100.0)
    for i in range(n):
        t = 2.0 + i * 1e-3
        w.vehicle_state(t, (0.9, 0.1, -0.2, 0.3), (0.1, -0.2, 0.3), (1.0, 2.0, -3.0 - i * 1e-3),
                        (0.4, -0.5, 0.6), (0.01 * i, -0.02, 0.5))
        w.setpoint(t, 0.03, -0.04, 0.5, 98.1, (1.0, 2.0, -3.5), None if i % 2 else (0.0, 0.0, -0.5),
                   "path" if i > 5 else "takeoff")
        if i > 2:
            w.control_axes(t, {"roll": {"z1": 0.1, "z2": 0.2, "z3": 0.3, "nn": 0.4, "u": 0.5,
                                        "u_obs": 0.44}, "pitch": {"z1": -1.0}})
        w.command(t, (0.5, -0.5, 0.1), 98.1, (0.01, -0.01, 0.02, 0.2), "torque")
        w.motors(t, (0.2, 0.21, 0.22, 0.23, 0.24, 0.25)[: 4 + i % 3])
        w.timing(t, 0.001, 0.0002, i // 10)
    w.event(2.0, "WARNING", "SIM: motor 2 fault gain 0.8")
    w.close()
    return w


def decode_like_foxglove(path):
    """{topic: [(log_time_ns, message)]} decoded from the file's own schemas only."""
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        classes = {}
        for sid, schema in summary.schemas.items():
            assert schema.encoding == "protobuf"
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)                      # dependencies come first in the set
            classes[sid] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "protobuf"
            m = classes[schema.id].FromString(message.data)
            assert len(unknown_fields.UnknownFieldSet(m)) == 0, channel.topic   # every byte known
            out.setdefault(channel.topic, []).append((message.log_time, m))
    return out


def test_every_channel_decodes_with_its_embedded_schema(tmp_path):
    p = tmp_path / "f.mcap"
    write(p)
    msgs = decode_like_foxglove(p)
    assert set(msgs) == {"/tick", "/vehicle/pose", "/tf", "/events"}
    ticks = msgs["/tick"]
    assert len(ticks) == 40 and ticks[0][0] == 2_000_000_000
    t7 = ticks[7][1]
    assert t7.DESCRIPTOR.full_name == "frbfnn.Tick"
    assert (t7.state.quat.w, t7.state.quat.z) == (f32(0.9), f32(0.3))
    assert t7.state.euler.roll == f32(0.07) and t7.state.pos_ned.z == f32(-3.007)
    assert t7.state.vel_ned.y == -0.5 and t7.state.rates_frd.r == f32(0.3)
    assert t7.setpoint.phase == "path" and t7.setpoint.thrust_n == f32(98.1)
    assert t7.setpoint.HasField("pos_ned_d") and not t7.setpoint.HasField("vel_ned_d")
    assert ticks[6][1].setpoint.vel_ned_d.z == -0.5
    assert t7.axes.roll.u_obs == f32(0.44) and t7.axes.roll.nn == f32(0.4)
    assert t7.axes.pitch.z1 == -1.0 and math.isnan(t7.axes.pitch.z2)   # missing key -> NaN
    assert not t7.axes.HasField("yaw") and not ticks[2][1].HasField("axes")
    assert t7.command.mode == "torque" and t7.command.torque_nm.pitch == -0.5
    assert t7.command.normalized.thrust == f32(0.2)
    assert [round(x, 6) for x in t7.motors.outputs] == [0.2, 0.21, 0.22, 0.23, 0.24]
    assert t7.timing.compute_s == f32(0.0002) and ticks[39][1].timing.missed == 3
    poses = msgs["/vehicle/pose"]
    assert len(poses) == 4 and poses[0][1].frame_id == "ned"      # 100 Hz of a 25 ms flight
    assert poses[0][1].pose.orientation.w == pytest.approx(0.9, rel=1e-7)
    assert poses[0][1].timestamp.ToNanoseconds() == poses[0][0]
    tfs = [m for _, m in msgs["/tf"]]
    assert {(m.parent_frame_id, m.child_frame_id) for m in tfs} == {("ned", "base_link"),
                                                                   ("enu", "ned")}
    (_, ev), = msgs["/events"]
    assert ev.level == 3 and ev.message == "SIM: motor 2 fault gain 0.8" and ev.name == "companion"


def test_our_reader_gives_the_same_values(tmp_path):
    p = tmp_path / "f.mcap"
    write(p)
    fox = decode_like_foxglove(p)["/tick"]
    log = open_log(p)
    mine = list(log.messages("/tick"))
    assert [t for t, _ in mine] == [t_ns / 1e9 for t_ns, _ in fox]
    for (_, m), (_, pb) in zip(mine, fox):
        assert m["state"]["euler"]["roll"] == pb.state.euler.roll
        assert m["timing"]["missed"] == pb.timing.missed
        assert m["motors"]["outputs"] == list(pb.motors.outputs)


# ---- the old JSON format ----------------------------------------------------------------
def test_old_json_log_reads_through_the_same_reader():
    log = open_log(FIXTURE)
    assert log.complete and "/tick" not in log.topics()
    assert {t: log.count(t) for t in ("/vehicle/state", "/setpoint", "/control/axes",
                                      "/command", "/motors", "/timing", "/events")} == {
        "/vehicle/state": 20, "/setpoint": 20, "/control/axes": 10, "/command": 20,
        "/motors": 20, "/timing": 20, "/events": 3}
    st = log.arrays("/vehicle/state", ["rates_frd.r", "pos_ned.z", "euler_deg.roll"])
    assert st["rates_frd.r"][4] == 4.3 and st["pos_ned.z"][2] == -3.02      # float64 in JSON
    sp = log.arrays("/setpoint", ["vel_ned_d.z", "phase"])
    assert math.isnan(sp["vel_ned_d.z"][0]) and sp["vel_ned_d.z"][10] == -0.5   # null -> NaN
    assert sp["phase"][9] == "takeoff" and sp["phase"][10] == "path"
    ax = dict(log.messages("/control/axes"))
    assert ax[5.003]["yaw"]["nn"] is None and ax[5.001]["yaw"]["nn"] == 0.4      # NaN -> null
    assert log.attachments["network_adapted.json"] == b'{"format": "x"}'


def test_old_json_log_evaluates_and_reviews():
    m = flight_metrics(FIXTURE)                      # the streaming path
    assert m["end_reason"] == "mission complete" and m["timing_samples"] == 20
    assert m["missed_deadlines"] == 3
    assert m["fault_events"] == [(5.01, "SIM: motor 2 fault gain 0.8")]
    text = review(FIXTURE)
    assert "scenario3" in text and "flight end: mission complete" in text


def test_a_cut_old_json_log_reads_up_to_the_cut(tmp_path):
    data = FIXTURE.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 200])          # inside the summary section
    log = open_log(cut)
    assert not log.complete and log.count("/vehicle/state") == 20
