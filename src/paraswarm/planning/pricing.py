"""Pricing every landing point from one solve: NLP sensitivity analysis (eq. 12-17).

At the solution of eq. 11 for the area centre ``theta_0``, the KKT system (eq. 14) is
differentiated with respect to the landing point (eq. 15-16): with the KKT matrix M
already factorised, ``M ds = -N_theta dtheta`` gives the first-order change of the whole
primal-dual solution (eq. 17). From it, for every landing point ``theta_k``:

* ``first_order``: ``R_0 + g . dtheta`` with ``g = dR*/dtheta``;
* ``second_order``: ``J*(theta_0) + g . dtheta + 1/2 dtheta' H dtheta`` where the
  value-function gradient ``g`` is the parameter multiplier (envelope theorem; CasADi's
  ``lam_p`` is ``-g``) and its Hessian ``H = dg / dtheta`` comes from the same sensitivity solve; this is
  the optimal control energy whenever the terminal slacks (and, with reach rows, their
  shortfalls) stay zero, and otherwise eq. 11's optimal value with those penalties;
* the predicted primal-dual solution ``s_0 + ds`` (eq. 17), used as the warm start of
  the solve to the assigned point.

The sensitivity solve (eq. 16) is the structured KKT factorisation of
:mod:`.sensitivity` by default, or CasADi's solver forward derivative; neither solves
the NLP again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .landing import LandingOCP, LandingSolution
from .sensitivity import SensitivityError

__all__ = ["PointPricing", "price_points"]


@dataclass
class PointPricing:
    """Sensitivity-based prices of a set of landing points for one parafoil.

    Attributes
    ----------
    points : ndarray (M, 2)
    first_order, second_order : ndarray (M,)
        Estimates of the cost to each point: ``first_order`` of the control energy
        ``R``, ``second_order`` of eq. 11's optimal value (``R`` where no penalty acts).
    gradient : ndarray (2,)
        ``dR*/dtheta`` at the reference point.
    hessian : ndarray (2, 2)
        ``d^2 J*/dtheta^2`` at the reference point.
    dw_dtheta, dlam_g_dtheta : ndarray
        Solution sensitivities (for warm-start predictions).
    time_s : float
        Wall time of the sensitivity computation and the M estimates.
    reference : LandingSolution
    """

    points: np.ndarray
    first_order: np.ndarray
    second_order: np.ndarray
    gradient: np.ndarray
    hessian: np.ndarray
    dw_dtheta: np.ndarray
    dlam_g_dtheta: np.ndarray
    time_s: float
    reference: LandingSolution

    def predicted_primal(self, k: int) -> np.ndarray:
        """Eq. 17's predicted primal solution for point ``k``."""
        dth = self.points[k] - np.asarray(self.reference.problem.target)
        return self.reference.w + self.dw_dtheta @ dth

    def predicted_duals(self, k: int) -> np.ndarray:
        """Eq. 17's predicted constraint multipliers for point ``k``."""
        dth = self.points[k] - np.asarray(self.reference.problem.target)
        return self.reference.lam_g + self.dlam_g_dtheta @ dth


def price_points(ocp: LandingOCP, reference: LandingSolution, points, method: str = "kkt") -> PointPricing:
    """Price landing ``points`` (M, 2) from the converged ``reference`` solution.

    Parameters
    ----------
    ocp : LandingOCP
    reference : LandingSolution
        A converged solve of eq. 11 (to the area centre, eq. 12).
    points : array_like (M, 2)
    method : {"kkt", "casadi"}
        ``"kkt"``: the structured KKT solve of :mod:`.sensitivity` (fast, default);
        ``"casadi"``: CasADi's solver forward derivative (the generic path, slower). Both
        solve the same eq. 16; the tests check they agree. If the structured solve meets
        a singular matrix it falls back to ``"casadi"``.

    Raises
    ------
    ValueError
        If the reference solve did not converge (its sensitivities are meaningless) or
        ``method`` is unknown.
    """
    if not reference.success:
        raise ValueError(f"cannot price from a failed reference solve (status {reference.status})")
    if method not in ("kkt", "casadi"):
        raise ValueError(f"price_points: method must be 'kkt' or 'casadi', got {method!r}")
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    t0 = time.perf_counter()
    prob = reference.problem
    P = prob.parameters(reference.psi_target)
    dw = None
    if method == "kkt":
        try:
            dw, dlam_g = ocp.kkt_sensitivity.solve(reference.w, P, reference.lam_g, reference.lam_w)
        except SensitivityError:
            dw = None
    if dw is None:
        dw, dlam_g = _casadi_sensitivity(ocp, reference, P)
    gradR = ocp.R_grad(reference.w).full().ravel() @ dw
    # Envelope theorem: dJ*/dtheta = dL/dtheta (-lambda_xy where theta enters only as
    # g_xy = ... - theta), its Hessian the total derivative of that along eq. 17.
    g_val, H = ocp.value_derivatives(reference.w, P, reference.lam_g, dw, dlam_g)
    dth = pts - np.asarray(prob.target)[None, :]
    first = reference.control_energy + dth @ gradR
    second = reference.objective + dth @ g_val + 0.5 * np.einsum("mi,ij,mj->m", dth, H, dth)
    return PointPricing(points=pts, first_order=first, second_order=second, gradient=gradR, hessian=H,
                        dw_dtheta=dw, dlam_g_dtheta=dlam_g, time_s=time.perf_counter() - t0, reference=reference)


def _casadi_sensitivity(ocp: LandingOCP, reference: LandingSolution, P: np.ndarray):
    """Eq. 16 through CasADi's solver forward derivative (no re-solve)."""
    lbw, ubw = ocp.bounds(reference.problem)
    fwd_p = np.zeros((P.size, 2))
    fwd_p[ocp.p_layout.slice("theta"), :] = np.eye(2)
    zero_w = np.zeros((ocp.n_w, 2))
    zero_g = np.zeros((ocp.n_g, 2))
    res = ocp.forward_sensitivity(
        x0=reference.w, p=P, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0, lam_x0=reference.lam_w, lam_g0=reference.lam_g,
        out_x=reference.w, out_f=reference.objective, out_g=np.zeros(ocp.n_g), out_lam_x=reference.lam_w,
        out_lam_g=reference.lam_g, out_lam_p=reference.lam_p,
        fwd_x0=zero_w, fwd_p=fwd_p, fwd_lbx=zero_w, fwd_ubx=zero_w, fwd_lbg=zero_g, fwd_ubg=zero_g,
        fwd_lam_x0=zero_w, fwd_lam_g0=zero_g,
    )
    return np.asarray(res["fwd_x"]), np.asarray(res["fwd_lam_g"])


def _silence_mumps_at_exit() -> None:
    """MUMPS, used for the sensitivity solves, prints a banner on stdout when CasADi
    releases it at interpreter exit; everything of ours (tracebacks included) is
    written by then, so the C-level stdout and stderr point at /dev/null for the
    teardown only."""
    import atexit
    import os
    import sys

    def _quiet():
        try:
            sys.stdout.flush()
            sys.stderr.flush()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
        except (OSError, ValueError):
            pass

    atexit.register(_quiet)


_silence_mumps_at_exit()
