"""Protobuf messages from a schema embedded in a file, and their conversion to plain dicts.

``message_class(name, file_descriptor_set_bytes)`` builds the class in a private descriptor pool
from the FileDescriptorSet alone (what Foxglove does with an MCAP schema record); nothing
compiled into this package is used, so a file decodes by what it carries.
``to_dict_function(descriptor)`` returns a converter compiled once per message type: every field
of the schema (proto3 scalars at their value, 0 when not on the wire), an absent sub-message as
None, a repeated field as a list, an enum as its number and a ``google.protobuf.Timestamp`` as
``{"sec": ..., "nsec": ...}`` (the shape the JSON logs used).
"""
from __future__ import annotations

from functools import lru_cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor

_TIMESTAMP = "google.protobuf.Timestamp"


@lru_cache(maxsize=64)
def message_class(name: str, fds: bytes):
    file_set = descriptor_pb2.FileDescriptorSet.FromString(fds)
    pool = descriptor_pool.DescriptorPool()
    pending = list(file_set.file)
    while pending:                       # add files after their dependencies
        progressed = False
        for f in list(pending):
            try:
                pool.Add(f)
            except TypeError:
                continue
            pending.remove(f)
            progressed = True
        if not progressed:
            pool.Add(pending[0])         # raises with the protobuf library's own reason
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _is_repeated(f) -> bool:
    rep = getattr(f, "is_repeated", None)
    return rep if isinstance(rep, bool) else f.label == FieldDescriptor.LABEL_REPEATED


def to_dict_function(desc, only=None):
    """The converter of one message type; ``only``: just these top-level fields."""
    return _compile(desc, {}, only)


def _compile(desc, done: dict, only=None):
    if desc.full_name == _TIMESTAMP:
        return lambda m: {"sec": m.seconds, "nsec": m.nanos}
    if desc.full_name in done and only is None:
        return done[desc.full_name]
    scalars, subs, rep_scalars, rep_subs = [], [], [], []
    cell = []

    def conv(m):
        return cell[0](m)
    if only is None:
        done[desc.full_name] = conv
    for f in desc.fields:
        if only is not None and f.name not in only:
            continue
        if f.type == FieldDescriptor.TYPE_MESSAGE:
            sub = _compile(f.message_type, done)
            (rep_subs if _is_repeated(f) else subs).append((f.name, sub))
        else:
            (rep_scalars if _is_repeated(f) else scalars).append(f.name)

    def convert(m):
        d = {name: getattr(m, name) for name in scalars}
        for name in rep_scalars:
            d[name] = list(getattr(m, name))
        for name, sub in subs:
            d[name] = sub(getattr(m, name)) if m.HasField(name) else None
        for name, sub in rep_subs:
            d[name] = [sub(x) for x in getattr(m, name)]
        return d
    cell.append(convert)
    return convert
