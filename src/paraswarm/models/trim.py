"""Trim of the 6-DOF model: steady straight glide and steady turns.

The kinematic planning model (eq. 10) needs a constant horizontal speed ``v_h``, sink
rate ``v_d`` and maximum turn rate ``psi_dot_max``; here they are computed from the
6-DOF model itself (never typed in), by solving for its equilibria in still air.

A steady turn at constant deflections is an equilibrium of the body-axis dynamics with
constant roll and pitch and a constant heading rate ``psi_dot``; then the body rates are
``omega_B = psi_dot (-sin theta, sin phi cos theta, cos phi cos theta)`` and the six
body-axis accelerations of eq. 2 vanish. Unknowns ``(phi, theta, u, v, w, psi_dot)``,
six equations, solved by Newton's method (CasADi ``rootfinder``) from the straight-glide
solution, continued in ``delta_a``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .params import PARAM_NAMES, ParafoilParams
from .sixdof import dynamics_functions, state_index

__all__ = ["TrimPoint", "trim", "glide", "turn_rate_curve", "yaw_rate_gain", "KinematicSpeeds", "kinematic_speeds"]


@dataclass(frozen=True)
class TrimPoint:
    """A steady flight condition of the 6-DOF model in still air.

    Attributes
    ----------
    delta_s, delta_a : float
        Symmetric and asymmetric deflection.
    state : ndarray, shape (12,)
        The trimmed state (position zero, heading zero).
    airspeed : float
        ``V``, m/s.
    alpha_deg, beta_deg : float
        Angles of attack and sideslip, deg.
    horizontal_speed : float
        Ground speed in the horizontal plane in still air, m/s.
    sink_rate : float
        Descent rate (positive down), m/s.
    turn_rate : float
        Heading rate ``psi_dot``, rad/s (positive toward +y, i.e. right turn).
    """

    delta_s: float
    delta_a: float
    state: np.ndarray
    airspeed: float
    alpha_deg: float
    beta_deg: float
    horizontal_speed: float
    sink_rate: float
    turn_rate: float

    @property
    def glide_ratio(self) -> float:
        """Horizontal distance per height lost in still air."""
        return self.horizontal_speed / self.sink_rate

    @property
    def phi_deg(self) -> float:
        """Roll angle, deg."""
        return float(np.degrees(self.state[3]))

    @property
    def theta_deg(self) -> float:
        """Pitch angle, deg."""
        return float(np.degrees(self.state[4]))


def _state_from_unknowns(z):
    phi, theta, u, v, w, psidot = (z[i] for i in range(6))
    om = psidot * ca.vertcat(-ca.sin(theta), ca.sin(phi) * ca.cos(theta), ca.cos(phi) * ca.cos(theta))
    return ca.vertcat(0, 0, 0, phi, theta, 0, u, v, w, om)


@lru_cache(maxsize=1)
def _solver() -> ca.Function:
    z = ca.SX.sym("z", 6)
    par = ca.SX.sym("par", 2 + len(PARAM_NAMES))  # delta_s, delta_a, p
    f = dynamics_functions().f_sa
    xdot = f(_state_from_unknowns(z), par[0:2], ca.DM.zeros(3), par[2:])
    g = ca.Function("trim_residual", [z, par], [xdot[6:12]])
    return ca.rootfinder("trim", "newton", g, {"abstol": 1e-11, "max_iter": 60, "error_on_fail": True})


@lru_cache(maxsize=1)
def _state_fn() -> ca.Function:
    z = ca.SX.sym("z", 6)
    return ca.Function("trim_state", [z], [_state_from_unknowns(z)])


def _solve(params: ParafoilParams, delta_s: float, delta_a: float, guess: np.ndarray) -> np.ndarray:
    par = np.concatenate([[delta_s, delta_a], params.to_vector()])
    try:
        z = np.asarray(_solver()(guess, par)).ravel()
    except RuntimeError as exc:  # Newton failed: report which condition
        raise RuntimeError(f"trim did not converge at delta_s={delta_s}, delta_a={delta_a}: {exc}") from exc
    return z


def trim(params: ParafoilParams | None = None, delta_s: float = 0.0, delta_a: float = 0.0) -> TrimPoint:
    """Steady glide (``delta_a = 0``) or steady turn of the 6-DOF model in still air.

    Parameters
    ----------
    params : ParafoilParams, optional
        Vehicle (nominal when omitted).
    delta_s, delta_a : float
        Deflections satisfying eq. 3 (``0 <= delta_s``, ``delta_s +- delta_a <= 1``).

    Raises
    ------
    ValueError
        Deflections outside eq. 3.
    RuntimeError
        Newton's method did not converge.
    """
    params = params or ParafoilParams()
    _check_eq3(delta_s, delta_a)
    z = _continue(params, delta_s, _straight_glide(params, delta_s), 0.0, delta_a)
    return _trim_point(params, delta_s, delta_a, z)


def _check_eq3(delta_s: float, delta_a: float) -> None:
    if delta_s < 0 or delta_s + abs(delta_a) > 1 + 1e-12:
        raise ValueError(
            f"trim: deflections must satisfy 0 <= delta_s and delta_s + |delta_a| <= 1 (eq. 3), "
            f"got delta_s={delta_s}, delta_a={delta_a}"
        )


def _straight_glide(params: ParafoilParams, delta_s: float) -> np.ndarray:
    """Newton from a guess at the moment-balance angle of attack."""
    a0 = -params.C_m0 / params.C_malpha
    return _solve(params, delta_s, 0.0, np.array([0.0, 0.0, 17.0 * np.cos(a0), 0.0, 17.0 * np.sin(a0), 0.0]))


def _continue(params: ParafoilParams, delta_s: float, z: np.ndarray, da_from: float, da_to: float) -> np.ndarray:
    """Continue a trim solution in delta_a (steps <= 0.05) so Newton always starts close."""
    for da in np.linspace(da_from, da_to, 1 + int(np.ceil(abs(da_to - da_from) / 0.05)))[1:]:
        z = _solve(params, delta_s, float(da), z)
    return z


def _trim_point(params: ParafoilParams, delta_s: float, delta_a: float, z: np.ndarray) -> TrimPoint:
    x = np.asarray(_state_fn()(z)).ravel()
    fun = dynamics_functions()
    xdot = np.asarray(fun.f_sa(x, [delta_s, delta_a], np.zeros(3), params.to_vector())).ravel()
    d = fun.diagnostics(x, [delta_s, delta_a], np.zeros(3), params.to_vector())
    return TrimPoint(
        delta_s=float(delta_s),
        delta_a=float(delta_a),
        state=x,
        airspeed=float(d[0]),
        alpha_deg=float(np.degrees(float(d[1]))),
        beta_deg=float(np.degrees(float(d[2]))),
        horizontal_speed=float(np.hypot(xdot[0], xdot[1])),
        sink_rate=float(-xdot[2]),
        turn_rate=float(xdot[5]),
    )


def glide(params: ParafoilParams | None = None, delta_s: float = 0.0) -> TrimPoint:
    """Steady straight glide at symmetric deflection ``delta_s``."""
    return trim(params, delta_s, 0.0)


def turn_rate_curve(
    params: ParafoilParams | None = None, delta_s: float = 0.0, delta_a: np.ndarray | None = None
) -> list[TrimPoint]:
    """Steady turns over a range of asymmetric deflection at fixed ``delta_s``.

    By default ``delta_a`` spans ``[0, 1 - delta_s]`` (the admissible range of eq. 3).
    """
    params = params or ParafoilParams()
    if delta_a is None:
        delta_a = np.linspace(0.0, 1.0 - delta_s, 11)
    out = []
    z = _straight_glide(params, delta_s)
    prev = 0.0
    for da in np.asarray(delta_a, dtype=float):
        _check_eq3(delta_s, float(da))
        z = _continue(params, delta_s, z, prev, float(da))
        prev = float(da)
        out.append(_trim_point(params, delta_s, float(da), z))
    return out


def yaw_rate_gain(params: ParafoilParams | None = None, brakes=None) -> tuple[np.ndarray, np.ndarray]:
    """The steady-turn yaw rate per unit asymmetric deflection, ``r / delta_a``
    (rad/s), at symmetric deflections ``brakes`` (default ``0, 0.1, ..., 0.9``):
    ``(brakes, gains)`` (beyond the paper: the steering check's model). The turn is
    linear in ``delta_a`` over its admissible range (eq. 3) to a few parts in a
    thousand, so one small deflection (0.05) gives the gain."""
    brakes = np.linspace(0.0, 0.9, 10) if brakes is None else np.asarray(brakes, dtype=float)
    (r,) = state_index("r")
    return brakes, np.array([trim(params, float(b), 0.05).state[r] / 0.05 for b in brakes])


@dataclass(frozen=True)
class KinematicSpeeds:
    """Speeds of the kinematic planning model (eq. 10), from the 6-DOF trim.

    Attributes
    ----------
    v_h : float
        Horizontal air-relative speed of the straight glide, m/s.
    v_d : float
        Sink rate of the straight glide, m/s (positive down).
    psi_dot_max : float
        Planning limit on the heading rate: ``turn_fraction`` times the vehicle's
        largest steady turn rate (``delta_s = 0``, ``delta_a = 1``, where eq. 3 admits
        the most asymmetric deflection), rad/s.
    delta_s : float
        The operating symmetric deflection the speeds belong to.
    max_turn_rate : float
        The vehicle's largest steady turn rate, rad/s.
    turn_fraction : float
        Share of ``max_turn_rate`` the planner may use (the rest is the tracking
        controller's margin).
    """

    v_h: float
    v_d: float
    psi_dot_max: float
    delta_s: float
    max_turn_rate: float = float("nan")
    turn_fraction: float = 1.0


def kinematic_speeds(params: ParafoilParams | None = None, delta_s: float = 0.5,
                     turn_fraction: float = 0.8) -> KinematicSpeeds:
    """``v_h``, ``v_d`` (straight glide at ``delta_s``) and ``psi_dot_max`` of eq. 10.

    ``psi_dot_max`` is ``turn_fraction`` of the steady turn rate at the same brake with
    the largest admissible asymmetric deflection (``delta_a = 1 - delta_s``, eq. 3), so
    the planner's speeds and turn rates belong to one operating point: planning turns
    that only a lower brake can fly (the largest rate over all brakes is at
    ``delta_s = 0``) makes the vehicle sink faster than the plan whenever it turns.
    """
    params = params or ParafoilParams()
    if not (0.0 <= delta_s < 1.0):
        raise ValueError(f"operating symmetric deflection delta_s must lie in [0, 1), got {delta_s}")
    if not (0.0 < turn_fraction <= 1.0):
        raise ValueError(f"turn_fraction must lie in (0, 1], got {turn_fraction}")
    g = glide(params, delta_s)
    rmax = abs(trim(params, delta_s, 1.0 - delta_s).turn_rate)
    return KinematicSpeeds(v_h=g.horizontal_speed, v_d=g.sink_rate, psi_dot_max=turn_fraction * rmax,
                           delta_s=delta_s, max_turn_rate=rmax, turn_fraction=turn_fraction)
