"""Vehicle models: parameters, the 6-DOF dynamics (eq. 1-3), trim, and the kinematic model (eq. 10)."""

from .kinematic import KIN_PARAM_NAMES, KIN_STATE_NAMES, KinematicModel, kinematic_function
from .params import AERO_COEFFICIENTS, PARAM_NAMES, ParafoilParams
from .sixdof import STATE_NAMES, SixDOF, controls_lr_to_sa, controls_sa_to_lr, dynamics_functions
from .trim import KinematicSpeeds, TrimPoint, glide, kinematic_speeds, trim, turn_rate_curve, yaw_rate_gain

__all__ = [
    "AERO_COEFFICIENTS",
    "KIN_PARAM_NAMES",
    "KIN_STATE_NAMES",
    "KinematicModel",
    "KinematicSpeeds",
    "PARAM_NAMES",
    "ParafoilParams",
    "STATE_NAMES",
    "SixDOF",
    "TrimPoint",
    "controls_lr_to_sa",
    "controls_sa_to_lr",
    "dynamics_functions",
    "glide",
    "kinematic_function",
    "kinematic_speeds",
    "trim",
    "turn_rate_curve",
    "yaw_rate_gain",
]
