"""The /tick schema record (companion/flightlog/schemas.py), as a reader without our code sees
it: a FileDescriptorSet of one proto3 file frbfnn/flightlog.proto, package frbfnn, whose fields
are the table in schemas.TICK_MESSAGES (numbers, types, labels)."""
from google.protobuf import descriptor_pb2

from companion.flightlog.schemas import TICK_MESSAGES, tick_file_descriptor, tick_schema_bytes, topics

FD = descriptor_pb2.FieldDescriptorProto


def test_the_tick_schema_is_one_proto3_file_of_package_frbfnn():
    fds = descriptor_pb2.FileDescriptorSet.FromString(tick_schema_bytes())
    (f,) = fds.file
    assert (f.name, f.package, f.syntax) == ("frbfnn/flightlog.proto", "frbfnn", "proto3")
    assert f == tick_file_descriptor()
    assert [m.name for m in f.message_type] == list(TICK_MESSAGES)
    assert topics()["/tick"] == ("frbfnn.Tick", tick_schema_bytes())


def test_fields_numbers_types_and_labels_by_hand():
    f = tick_file_descriptor()
    msgs = {m.name: {x.name: x for x in m.field} for m in f.message_type}
    t = msgs["Timing"]
    assert (t["period_s"].number, t["period_s"].type, t["period_s"].label) == (1, FD.TYPE_FLOAT, FD.LABEL_OPTIONAL)
    assert (t["missed"].number, t["missed"].type) == (3, FD.TYPE_FIXED32)
    o = msgs["Motors"]["outputs"]
    assert (o.number, o.type, o.label) == (1, FD.TYPE_FLOAT, FD.LABEL_REPEATED)
    ph = msgs["Setpoint"]["phase"]
    assert (ph.number, ph.type, ph.label) == (7, FD.TYPE_STRING, FD.LABEL_OPTIONAL)
    st = msgs["Tick"]["state"]
    assert (st.number, st.type, st.type_name, st.label) == (1, FD.TYPE_MESSAGE, ".frbfnn.VehicleState",
                                                            FD.LABEL_OPTIONAL)
    assert [x.number for x in f.message_type[-1].field] == [1, 2, 3, 4, 5, 6]        # Tick
    assert sorted(msgs["Axis"]) == ["nn", "u", "u_obs", "z1", "z2", "z3"]             # u_sat, x_d not stored
    labels = {x.label for m in f.message_type for x in m.field if x.name != "outputs"}
    assert labels == {FD.LABEL_OPTIONAL}
