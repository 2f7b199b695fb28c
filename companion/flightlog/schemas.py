"""JSON Schemas of the flight log's channels (MCAP schema encoding ``jsonschema``, message
encoding ``json``).

Three Foxglove well-known schemas, written here from their documented fields so Foxglove opens the
file without setup (foxglove.PoseInFrame, foxglove.FrameTransform, foxglove.Log), and our own
``frbfnn.*`` schemas for plots. Units: SI, angles in rad unless a field says ``_deg``.

Frames (docs/flightlog.md): poses are published unchanged in the world frame ``ned`` (x north,
y east, z down) and the body frame ``base_link`` is FRD. Both are right-handed, so Foxglove's 3D
panel draws them correctly, just "upside down" if the display frame is ``ned``. ``/tf`` also
carries a fixed transform ``enu`` -> ``ned`` so choosing ``enu`` as the display frame gives the
usual z-up view.
"""
from __future__ import annotations

import json

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

# Foxglove level numbers (foxglove.Log / LogLevel enum).
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}

WORLD_FRAME = "ned"
BODY_FRAME = "base_link"
ENU_FRAME = "enu"


def _num() -> dict:
    return {"type": "number"}


def _opt_num() -> dict:
    """A number that may be null (a non-finite float is written as null)."""
    return {"type": ["number", "null"]}


def _obj(fields, *, nullable: bool = False, desc: str = "") -> dict:
    props = {f: _opt_num() for f in fields}
    s: dict = {"type": ["object", "null"] if nullable else "object", "properties": props}
    if desc:
        s["description"] = desc
    return s


_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "description": "Vehicle time since boot (same as the MCAP log_time)",
}
_VEC3 = _obj("xyz")
_QUAT_XYZW = _obj("xyzw", desc="Quaternion (x, y, z, w)")
_XYZ_NED = _obj("xyz", desc="NED components")


def _schema(title: str, props: dict, desc: str) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": desc,
        "type": "object",
        "properties": {"timestamp": _TIME, **props},
    }


POSE_IN_FRAME = _schema(
    "foxglove.PoseInFrame",
    {
        "frame_id": {"type": "string"},
        "pose": {
            "type": "object",
            "properties": {"position": _VEC3, "orientation": _QUAT_XYZW},
        },
    },
    "A timestamped pose in a named coordinate frame",
)

FRAME_TRANSFORM = _schema(
    "foxglove.FrameTransform",
    {
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VEC3,
        "rotation": _QUAT_XYZW,
    },
    "A transform between two reference frames in 3D space",
)

LOG = _schema(
    "foxglove.Log",
    {
        "level": {
            "type": "integer",
            "description": "UNKNOWN 0, DEBUG 1, INFO 2, WARNING 3, ERROR 4, FATAL 5",
            "oneOf": [{"title": k, "const": v} for k, v in LOG_LEVELS.items()],
        },
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "A log message",
)

VEHICLE_STATE = _schema(
    "frbfnn.VehicleState",
    {
        "quat": _obj("wxyz", desc="body FRD -> world NED, Hamilton (w, x, y, z)"),
        "euler": _obj(("roll", "pitch", "yaw"), desc="rad"),
        "euler_deg": _obj(("roll", "pitch", "yaw"), desc="deg (for plots)"),
        "rates_frd": _obj("pqr", desc="body rates, rad/s"),
        "pos_ned": _obj("xyz", desc="m"),
        "vel_ned": _obj("xyz", desc="m/s"),
    },
    "Vehicle state as the companion received it",
)

SETPOINT = _schema(
    "frbfnn.Setpoint",
    {
        "roll_d": _opt_num(),
        "pitch_d": _opt_num(),
        "yaw_d": _opt_num(),
        "att_d_deg": _obj(("roll", "pitch", "yaw"), desc="desired attitude, deg (for plots)"),
        "thrust_n": _opt_num(),
        "pos_ned_d": _obj("xyz", nullable=True, desc="desired position, m (null if none)"),
        "vel_ned_d": _obj("xyz", nullable=True, desc="desired velocity, m/s (null if none)"),
        "phase": {"type": "string", "description": "mission phase"},
    },
    "Desired attitude (rad), collective thrust (N), position/velocity reference, mission phase",
)

_AXIS_FIELDS = ("z1", "z2", "z3", "nn", "u", "u_sat", "u_obs", "x_d")
_AXIS = _obj(
    _AXIS_FIELDS,
    nullable=True,
    desc="ESO states z1..z3, network output nn, law u (unsaturated), u_sat, torque the observer "
         "was fed for the last period u_obs (applied, from the motor outputs, or u_sat), reference x_d",
)
CONTROL_AXES = _schema(
    "frbfnn.ControlAxes",
    {"roll": _AXIS, "pitch": _AXIS, "yaw": _AXIS},
    "Per-axis controller internals (paper Eqs. 17-30 observer, 31-42 network)",
)

COMMAND = _schema(
    "frbfnn.Command",
    {
        "torque_nm": _obj(("roll", "pitch", "yaw"), desc="body torque, N m"),
        "thrust_n": _opt_num(),
        "normalized": _obj(
            ("roll", "pitch", "yaw", "thrust"),
            desc="SET_ACTUATOR_CONTROL_TARGET controls[0..3] as sent",
        ),
        "mode": {"type": "string"},
    },
    "What the companion sent",
)

MOTORS = _schema(
    "frbfnn.Motors",
    {"outputs": {"type": "array", "items": _opt_num(), "description": "motor throttle 0..1"}},
    "ACTUATOR_OUTPUT_STATUS from the autopilot",
)

TIMING = _schema(
    "frbfnn.Timing",
    {
        "period_s": _opt_num(),
        "compute_s": _opt_num(),
        "missed": {"type": "integer", "description": "deadlines missed since the start (cumulative)"},
    },
    "Control loop timing",
)

# topic -> (schema name, schema dict). Every channel of a flight log, in registration order.
TOPICS: dict[str, tuple[str, dict]] = {
    "/vehicle/state": ("frbfnn.VehicleState", VEHICLE_STATE),
    "/vehicle/pose": ("foxglove.PoseInFrame", POSE_IN_FRAME),
    "/tf": ("foxglove.FrameTransform", FRAME_TRANSFORM),
    "/setpoint": ("frbfnn.Setpoint", SETPOINT),
    "/control/axes": ("frbfnn.ControlAxes", CONTROL_AXES),
    "/command": ("frbfnn.Command", COMMAND),
    "/motors": ("frbfnn.Motors", MOTORS),
    "/timing": ("frbfnn.Timing", TIMING),
    "/events": ("foxglove.Log", LOG),
}


def schema_bytes(schema: dict) -> bytes:
    """The schema text stored in the MCAP Schema record."""
    return json.dumps(schema, separators=(",", ":")).encode()
