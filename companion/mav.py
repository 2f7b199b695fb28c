"""The one place the companion imports pymavlink: MAVLink 2 is forced before the import.

`MAVLINK20=1` must be in the environment before `pymavlink.mavutil` is first imported, otherwise
pymavlink loads the v1.0 dialect and only switches after it sees a v2 packet (docs/architecture.md,
"MAVLink wire contract"). Every companion module that needs MAVLink imports it from here.
"""
import os

os.environ["MAVLINK20"] = "1"
os.environ.setdefault("MAVLINK_DIALECT", "common")

from pymavlink import mavutil  # noqa: E402  (must follow the environment setting)

mavutil.set_dialect("common")
mavlink = mavutil.mavlink

if mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pragma: no cover - only if pymavlink changes
    raise ImportError("pymavlink did not load the MAVLink 2 dialect")

__all__ = ["mavutil", "mavlink"]
