"""The 4-state kinematic glide model of the planning layer (seed paper eq. 10, eq. 26).

State ``(x, y, h, psi)``, control the heading rate ``u_psi`` with
``|u_psi| <= psi_dot_max``:

    x' = (v_h + lambda_h) cos(psi) + w_x
    y' = (v_h + lambda_h) sin(psi) + w_y
    h' = -(v_d + lambda_d)
    psi' = u_psi

``v_h``, ``v_d`` and ``psi_dot_max`` come from the 6-DOF trim
(:func:`paraswarm.models.trim.kinematic_speeds`); ``(lambda_h, lambda_d)`` are the
moving-horizon correction parameters of eq. 26 (zero for the uncorrected model).
``w_x`` is the known constant wind; ``w_y`` (zero in the paper) lets a wind estimate
beyond the paper's enter the same model.

The model is written once, symbolically, in :func:`kinematic_rhs_expr`; planning and
correction use :func:`kinematic_function` and this module's NumPy helpers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .params import ParafoilParams
from .trim import KinematicSpeeds, kinematic_speeds

__all__ = [
    "KinematicModel",
    "KIN_STATE_NAMES",
    "KIN_PARAM_NAMES",
    "kinematic_rhs_expr",
    "kinematic_function",
]

KIN_STATE_NAMES = ("x", "y", "h", "psi")
#: Order of the kinematic model's parameter vector.
KIN_PARAM_NAMES = ("v_h", "v_d", "w_x", "w_y", "lambda_h", "lambda_d")


def kinematic_rhs_expr(x, u_psi, theta):
    """Symbolic right-hand side of eq. 10 with the eq. 26 corrections.

    Parameters
    ----------
    x : casadi 4-vector ``(x, y, h, psi)``
    u_psi : casadi scalar, heading rate, rad/s
    theta : casadi 6-vector ordered as :data:`KIN_PARAM_NAMES`
    """
    v_h = theta[0] + theta[4]
    v_d = theta[1] + theta[5]
    return ca.vertcat(v_h * ca.cos(x[3]) + theta[2], v_h * ca.sin(x[3]) + theta[3], -v_d, u_psi)


@lru_cache(maxsize=1)
def kinematic_function() -> ca.Function:
    """``(x[4], u_psi, theta[6]) -> xdot[4]`` as a CasADi function."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u_psi")
    th = ca.SX.sym("theta", len(KIN_PARAM_NAMES))
    return ca.Function("kinematic", [x, u, th], [kinematic_rhs_expr(x, u, th)], ["x", "u_psi", "theta"], ["xdot"])


@dataclass(frozen=True)
class KinematicModel:
    """Parameters of one parafoil's kinematic model (eq. 10).

    Attributes
    ----------
    v_h, v_d : float
        Trim horizontal speed and sink rate, m/s.
    psi_dot_max : float
        Maximum heading rate, rad/s.
    w_x, w_y : float
        Known constant wind, m/s (``w_y = 0`` in the paper).
    lambda_h, lambda_d : float
        Moving-horizon corrections of eq. 26, m/s.
    """

    v_h: float
    v_d: float
    psi_dot_max: float
    w_x: float = 0.0
    w_y: float = 0.0
    lambda_h: float = 0.0
    lambda_d: float = 0.0

    def __post_init__(self):
        for name in ("v_h", "v_d", "psi_dot_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"kinematic model: {name} must be a positive finite number, got {v!r}")

    @classmethod
    def from_trim(
        cls, params: ParafoilParams | None = None, wind_speed: float = 0.0, delta_s: float = 0.5,
        turn_fraction: float = 0.8,
    ) -> "KinematicModel":
        """Speeds from the 6-DOF trim at operating brake ``delta_s`` (never typed in)."""
        s: KinematicSpeeds = kinematic_speeds(params, delta_s, turn_fraction)
        return cls(v_h=s.v_h, v_d=s.v_d, psi_dot_max=s.psi_dot_max, w_x=float(wind_speed))

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector in the order of :data:`KIN_PARAM_NAMES`."""
        return np.array([self.v_h, self.v_d, self.w_x, self.w_y, self.lambda_h, self.lambda_d])

    def rhs(self, x, u_psi) -> np.ndarray:
        """NumPy right-hand side of eq. 10 (through the one symbolic definition)."""
        return np.asarray(kinematic_function()(np.asarray(x, float), float(u_psi), self.theta)).ravel()

    def propagate(self, x0, u_psi: float, dt: float) -> np.ndarray:
        """Exact solution of eq. 10 over ``dt`` under constant ``u_psi`` (closed form).

        Used as independent truth for the collocation and correction layers.
        """
        x0 = np.asarray(x0, dtype=float)
        v = self.v_h + self.lambda_h
        psi0 = x0[3]
        psi1 = psi0 + u_psi * dt
        if abs(u_psi * dt) < 1e-9:
            dx = v * np.cos(psi0) * dt
            dy = v * np.sin(psi0) * dt
        else:
            dx = v / u_psi * (np.sin(psi1) - np.sin(psi0))
            dy = -v / u_psi * (np.cos(psi1) - np.cos(psi0))
        return np.array([
            x0[0] + dx + self.w_x * dt,
            x0[1] + dy + self.w_y * dt,
            x0[2] - (self.v_d + self.lambda_d) * dt,
            psi1,
        ])
