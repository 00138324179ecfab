"""paraswarm: coordinated guidance and control for multiple parafoil landing.

Reference implementation of Wei, Shao and Biegler, "Coordinated guidance and control
for multiple parafoil system landing". Layers, importing downward only:

``models`` (parameters, 6-DOF, trim, kinematic) and ``wind``; ``sim`` (truth
simulator); ``scenario``; then planning, control, coordination and the closed loop;
``report`` and ``cli`` on top.
"""

__version__ = "0.1.0"

from .models import KinematicModel, ParafoilParams, SixDOF  # noqa: E402
from .planning.allocation import allocate  # noqa: E402
from .scenario import Scenario, ScenarioError, load_scenario  # noqa: E402

__all__ = [
    "KinematicModel",
    "ParafoilParams",
    "Scenario",
    "ScenarioError",
    "SixDOF",
    "allocate",
    "load_scenario",
    "__version__",
]
