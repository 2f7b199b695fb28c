"""Schemas of the flight log's channels: protobuf, embedded in the MCAP file as a
FileDescriptorSet (schema encoding ``protobuf``), so Foxglove decodes every channel from the file
alone (docs/flightlog.md).

- ``/tick`` ``frbfnn.Tick``: ONE message per control tick, everything the loop logged that tick
  (state, setpoint, controller internals, command, motors, timing) as nested sub-messages. Our own
  schema, built here as a FileDescriptorProto from ``TICK_MESSAGES`` (the one definition; the
  writer's encoder is derived from it, ``tick_encoding.py``). Telemetry floats are ``float``
  (32 bit): the state and the sent controls are float32 on the MAVLink wire already, the
  internals keep 7 significant digits.
- ``/vehicle/pose`` ``foxglove.PoseInFrame``, ``/tf`` ``foxglove.FrameTransform``, ``/events``
  ``foxglove.Log``: Foxglove's well-known schemas from ``foxglove-schemas-protobuf``. Pose and tf
  are views of the state for the 3D panel, written at a display rate, not every tick.

Frames: poses are published unchanged in the world frame ``ned`` (x north, y east, z down), the
body frame ``base_link`` is FRD; ``/tf`` also carries a fixed ``enu`` -> ``ned`` transform so the
display frame ``enu`` gives the usual z-up view.

Old logs (JSON messages with ``jsonschema`` schemas, one topic per kind) are still read:
``LEGACY_JSON_TOPICS`` names their schemas.
"""
from __future__ import annotations

from google.protobuf import descriptor_pb2
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"

# Foxglove level numbers (foxglove.Log / LogLevel enum).
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}


def level_number(level) -> int:
    """An event level (a name, its usual aliases, or a number 0..5) as its foxglove.Log number;
    anything else is 0 (UNKNOWN)."""
    if isinstance(level, int):
        return level if 0 <= level <= 5 else 0
    s = str(level).upper()
    s = {"WARN": "WARNING", "CRITICAL": "FATAL", "ERR": "ERROR"}.get(s, s)
    return LOG_LEVELS.get(s, 0)

WORLD_FRAME = "ned"
BODY_FRAME = "base_link"
ENU_FRAME = "enu"

TICK_TOPIC = "/tick"
TICK_SCHEMA = "frbfnn.Tick"
PROTO_FILE = "frbfnn/flightlog.proto"

# ---- frbfnn.Tick, field by field ----------------------------------------------------------
# message name -> [(field name, number, type, comment)]; type: 'float', 'fixed32', 'string',
# 'repeated float' (packed) or another message name of this table. Units: SI, rad.
TICK_MESSAGES: dict[str, list[tuple[str, int, str, str]]] = {
    "Vector3": [("x", 1, "float", ""), ("y", 2, "float", ""), ("z", 3, "float", "")],
    "QuaternionWXYZ": [("w", 1, "float", ""), ("x", 2, "float", ""), ("y", 3, "float", ""),
                       ("z", 4, "float", "")],
    "Euler": [("roll", 1, "float", "rad"), ("pitch", 2, "float", "rad"),
              ("yaw", 3, "float", "rad")],
    "Rates": [("p", 1, "float", "rad/s"), ("q", 2, "float", "rad/s"), ("r", 3, "float", "rad/s")],
    "VehicleState": [("quat", 1, "QuaternionWXYZ", "body FRD -> world NED, Hamilton"),
                     ("euler", 2, "Euler", "rad"), ("rates_frd", 3, "Rates", "body rates"),
                     ("pos_ned", 4, "Vector3", "m"), ("vel_ned", 5, "Vector3", "m/s")],
    "Setpoint": [("roll_d", 1, "float", "rad"), ("pitch_d", 2, "float", "rad"),
                 ("yaw_d", 3, "float", "rad"), ("thrust_n", 4, "float", "N"),
                 ("pos_ned_d", 5, "Vector3", "m, absent if none"),
                 ("vel_ned_d", 6, "Vector3", "m/s, absent if none"),
                 ("phase", 7, "string", "mission phase")],
    # u_sat (6) and x_d (8) are not stored: they are the tick's command.torque_nm and
    # setpoint attitude; the reader puts them back into its /control/axes stream.
    "Axis": [("z1", 1, "float", "ESO angle estimate (Eqs. 17-30)"),
             ("z2", 2, "float", "ESO rate estimate"), ("z3", 3, "float", "ESO total disturbance"),
             ("nn", 4, "float", "network output (Eqs. 31-42)"), ("u", 5, "float", "law, unsaturated"),
             ("u_obs", 7, "float", "torque the observer was fed for the last period")],
    "ControlAxes": [("roll", 1, "Axis", ""), ("pitch", 2, "Axis", ""), ("yaw", 3, "Axis", "")],
    "Normalized": [("roll", 1, "float", ""), ("pitch", 2, "float", ""), ("yaw", 3, "float", ""),
                   ("thrust", 4, "float", "SET_ACTUATOR_CONTROL_TARGET controls[0..3] as sent")],
    # thrust_n (2) is not stored: it is the tick's setpoint.thrust_n (the reader copies it).
    "Command": [("torque_nm", 1, "Euler", "body torque, N m (roll, pitch, yaw)"),
                ("normalized", 3, "Normalized", "as sent"), ("mode", 4, "string", "output mode")],
    "Motors": [("outputs", 1, "repeated float", "ACTUATOR_OUTPUT_STATUS throttles 0..1")],
    "Timing": [("period_s", 1, "float", "measured period"), ("compute_s", 2, "float", "step time"),
               ("missed", 3, "fixed32", "deadlines missed so far (cumulative)")],
    "Tick": [("state", 1, "VehicleState", ""), ("setpoint", 2, "Setpoint", ""),
             ("axes", 3, "ControlAxes", "absent when the controller did not run"),
             ("command", 4, "Command", ""), ("motors", 5, "Motors", ""),
             ("timing", 6, "Timing", "")],
}

# The reader's streams (the topics of the old one-topic-per-kind layout) -> Tick field.
TICK_STREAMS = {"/vehicle/state": "state", "/setpoint": "setpoint", "/control/axes": "axes",
                "/command": "command", "/motors": "motors", "/timing": "timing"}

_FD = descriptor_pb2.FieldDescriptorProto
_SCALAR = {"float": _FD.TYPE_FLOAT, "fixed32": _FD.TYPE_FIXED32, "string": _FD.TYPE_STRING}


def tick_file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """frbfnn/flightlog.proto as a FileDescriptorProto (proto3)."""
    f = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE, package="frbfnn", syntax="proto3")
    for name, fields in TICK_MESSAGES.items():
        m = f.message_type.add(name=name)
        for fname, number, ftype, _ in fields:
            fd = m.field.add(name=fname, number=number, label=_FD.LABEL_OPTIONAL)
            if ftype.startswith("repeated "):
                fd.label = _FD.LABEL_REPEATED
                ftype = ftype.split()[1]
            if ftype in _SCALAR:
                fd.type = _SCALAR[ftype]
            else:
                fd.type = _FD.TYPE_MESSAGE
                fd.type_name = f".frbfnn.{ftype}"
    return f


def _file_set(file_descriptor) -> bytes:
    """A FileDescriptorSet of ``file_descriptor`` (a protobuf FileDescriptor) and its imports,
    dependencies first."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fds.file.add().ParseFromString(fd.serialized_pb)

    add(file_descriptor)
    return fds.SerializeToString()


def tick_schema_bytes() -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(tick_file_descriptor())
    return fds.SerializeToString()


# topic -> (schema name, FileDescriptorSet bytes). Every channel of a flight log, in order.
def topics() -> dict[str, tuple[str, bytes]]:
    return {
        TICK_TOPIC: (TICK_SCHEMA, tick_schema_bytes()),
        "/vehicle/pose": (PoseInFrame.DESCRIPTOR.full_name, _file_set(PoseInFrame.DESCRIPTOR.file)),
        "/tf": (FrameTransform.DESCRIPTOR.full_name, _file_set(FrameTransform.DESCRIPTOR.file)),
        "/events": (Log.DESCRIPTOR.full_name, _file_set(Log.DESCRIPTOR.file)),
    }


TOPIC_SCHEMAS = {TICK_TOPIC: TICK_SCHEMA, "/vehicle/pose": "foxglove.PoseInFrame",
                 "/tf": "foxglove.FrameTransform", "/events": "foxglove.Log"}

# The JSON layout written before the protobuf one (read, never written): topic -> schema name.
LEGACY_JSON_TOPICS = {
    "/vehicle/state": "frbfnn.VehicleState", "/vehicle/pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform", "/setpoint": "frbfnn.Setpoint",
    "/control/axes": "frbfnn.ControlAxes", "/command": "frbfnn.Command",
    "/motors": "frbfnn.Motors", "/timing": "frbfnn.Timing", "/events": "foxglove.Log",
}
