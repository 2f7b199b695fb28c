"""Decoding protobuf from a FileDescriptorSet alone (companion/flightlog/protobuf_dict.py), as
Foxglove does with an MCAP schema record: files added after their dependencies whatever their
order in the set, messages to plain dicts (absent sub-message None, repeated fields lists,
Timestamp {"sec", "nsec"}), and `only` for a few top-level fields."""
from types import SimpleNamespace

import pytest
from google.protobuf import descriptor_pb2

from companion.flightlog.protobuf_dict import _is_repeated, message_class, to_dict_function
from companion.flightlog.schemas import _file_set


def _pose_set(reverse: bool) -> bytes:
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    fds = descriptor_pb2.FileDescriptorSet.FromString(_file_set(PoseInFrame.DESCRIPTOR.file))
    if reverse:                       # dependents first: the loader must retry them
        files = list(fds.file)[::-1]
        del fds.file[:]
        fds.file.extend(files)
    return fds.SerializeToString()


@pytest.mark.parametrize("reverse", [False, True])
def test_a_set_in_any_order_gives_the_message_and_its_dict(reverse):
    data = _pose_set(reverse)
    names = [f.name for f in descriptor_pb2.FileDescriptorSet.FromString(data).file]
    assert names[0 if reverse else -1] == "foxglove/PoseInFrame.proto" and len(names) == 5
    cls = message_class("foxglove.PoseInFrame", data)
    m = cls()
    m.timestamp.seconds, m.timestamp.nanos = 12, 500
    m.frame_id = "ned"
    m.pose.position.x, m.pose.position.z = 1.5, -2.0
    d = to_dict_function(cls.DESCRIPTOR)(cls.FromString(m.SerializeToString()))
    assert d == {"frame_id": "ned", "timestamp": {"sec": 12, "nsec": 500},
                 "pose": {"position": {"x": 1.5, "y": 0.0, "z": -2.0}, "orientation": None}}


def test_a_set_missing_a_dependency_raises_protobufs_reason():
    fds = descriptor_pb2.FileDescriptorSet.FromString(_pose_set(False))
    last = fds.file[-1]
    del fds.file[:]
    fds.file.append(last)             # PoseInFrame without Pose and Timestamp
    message_class.cache_clear()
    with pytest.raises(TypeError):
        message_class("foxglove.PoseInFrame", fds.SerializeToString())


def test_repeated_scalars_and_messages_become_lists_and_only_selects_fields():
    f = descriptor_pb2.FileDescriptorProto(name="t/r.proto", package="t", syntax="proto3")
    FD = descriptor_pb2.FieldDescriptorProto
    item = f.message_type.add(name="Item")
    item.field.add(name="v", number=1, type=FD.TYPE_FLOAT, label=FD.LABEL_OPTIONAL)
    bag = f.message_type.add(name="Bag")
    bag.field.add(name="xs", number=1, type=FD.TYPE_FLOAT, label=FD.LABEL_REPEATED)
    bag.field.add(name="items", number=2, type=FD.TYPE_MESSAGE, type_name=".t.Item", label=FD.LABEL_REPEATED)
    bag.field.add(name="one", number=3, type=FD.TYPE_MESSAGE, type_name=".t.Item", label=FD.LABEL_OPTIONAL)
    bag.field.add(name="name", number=4, type=FD.TYPE_STRING, label=FD.LABEL_OPTIONAL)
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(f)
    cls = message_class("t.Bag", fds.SerializeToString())
    m = cls(xs=[0.5, 0.25], name="b")
    m.items.add(v=1.0)
    m.items.add(v=2.0)
    m.one.v = 4.0
    assert to_dict_function(cls.DESCRIPTOR)(m) == {"name": "b", "xs": [0.5, 0.25],
                                                   "one": {"v": 4.0}, "items": [{"v": 1.0}, {"v": 2.0}]}
    assert to_dict_function(cls.DESCRIPTOR, {"items", "name"})(m) == {"name": "b", "items": [{"v": 1.0}, {"v": 2.0}]}
    assert to_dict_function(cls.DESCRIPTOR, {"one"})(cls()) == {"one": None}
    # the same converter serves a type met twice (Item under items and under one)
    conv = to_dict_function(cls.DESCRIPTOR)
    assert conv(cls(one={"v": 3.0}))["one"] == {"v": 3.0}


def test_a_recursive_message_type_converts():
    f = descriptor_pb2.FileDescriptorProto(name="t/n.proto", package="t", syntax="proto3")
    FD = descriptor_pb2.FieldDescriptorProto
    node = f.message_type.add(name="Node")
    node.field.add(name="v", number=1, type=FD.TYPE_FLOAT, label=FD.LABEL_OPTIONAL)
    node.field.add(name="next", number=2, type=FD.TYPE_MESSAGE, type_name=".t.Node", label=FD.LABEL_OPTIONAL)
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(f)
    cls = message_class("t.Node", fds.SerializeToString())
    m = cls(v=1.0)
    m.next.v = 2.0
    m.next.next.v = 3.0
    assert to_dict_function(cls.DESCRIPTOR)(m) == \
        {"v": 1.0, "next": {"v": 2.0, "next": {"v": 3.0, "next": None}}}


def test_is_repeated_on_a_protobuf_with_only_labels():
    assert _is_repeated(SimpleNamespace(is_repeated=True)) is True
    assert _is_repeated(SimpleNamespace(is_repeated=False)) is False
    assert _is_repeated(SimpleNamespace(label=3)) is True          # LABEL_REPEATED
    assert _is_repeated(SimpleNamespace(label=1)) is False         # LABEL_OPTIONAL
