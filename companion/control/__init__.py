"""Companion control core: pure code, no I/O, no clocks (see docs/control.md)."""
from .attitude import (AttitudeCommand, AttitudeController, AttitudeSetpoint, AxisController, AxisDiag,
                       AxisState3, CONTROLLERS, make_attitude_controller)
from .ground import GroundContact
from .mission import Mission, Reference
from .output import TorqueOutput, attitude_target, euler_to_quat, normalise_thrust
from .params import (AttitudeParams, BacksteppingParams, ControlParams, LadrcParams, MissionParams,
                     NetworkParams, PositionParams, VehicleParams)
from .position import PositionController

__all__ = [
    "AttitudeCommand", "AttitudeController", "AttitudeSetpoint", "AxisController", "AxisDiag", "AxisState3",
    "CONTROLLERS", "make_attitude_controller", "GroundContact", "Mission", "Reference", "TorqueOutput", "attitude_target",
    "euler_to_quat", "normalise_thrust", "AttitudeParams", "BacksteppingParams", "ControlParams",
    "LadrcParams", "MissionParams", "NetworkParams", "PositionParams", "VehicleParams", "PositionController",
]
