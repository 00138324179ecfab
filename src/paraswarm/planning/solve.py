"""The solve of the landing problem's NLP: IPOPT's options from the settings, the warm
start of one NLP of the family from another's vector, IPOPT's call, and the verdict on
its output (eq. 11's exact-penalty condition on ``beta``, the terminal tolerances).

Shared by the per-vehicle eq. 11 and eq. 25 (:class:`~.landing.LandingOCP`) and the
centralized eq. 8 (:func:`~.centralized.plan_centralized`).
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..settings import LandingSettings
from .layout import VectorLayout
from .transcription import ALTITUDE, HORIZONTAL, STATE

__all__ = ["beta_condition", "fit_constraint_duals", "fit_primal", "ipopt_options", "run_ipopt", "terminal_met"]


def ipopt_options(settings: LandingSettings, avoidance: bool, warm: bool, sensitivities: bool = True) -> dict:
    """IPOPT's options (CasADi ``nlpsol``) of a landing NLP.

    Parameters
    ----------
    settings : LandingSettings
        ``max_iter``, ``tol`` (eq. 11) or ``avoidance_max_iter``, ``avoidance_tol``
        (eq. 25), ``max_cpu_time``, and for a warm start ``avoidance_mu_init``.
    avoidance : bool
        The NLP is eq. 25 (moving obstacles).
    warm : bool
        A primal-dual start near a solution (IPOPT's warm-start options).
    sensitivities : bool
        The parametric sensitivities of eq. 14-17 are wanted: the parameter multipliers
        computed, inactive bound multipliers clipped, MUMPS for their linear systems.
    """
    s = settings
    opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.max_iter": s.avoidance_max_iter if avoidance else s.max_iter,
        "ipopt.max_cpu_time": s.max_cpu_time,
        "ipopt.tol": s.avoidance_tol if avoidance else s.tol,
        "ipopt.linear_solver": "mumps",
        "calc_lam_p": bool(sensitivities),
        "error_on_fail": False,
    }
    if sensitivities:
        # Parametric sensitivities (eq. 14-17): without clipping, multipliers of
        # inactive bounds leak into the KKT system and the sensitivities are wrong;
        # MUMPS solves their linear systems.
        opts.update({"clip_inactive_lam": True, "sens_linsol": "mumps"})
    # The NLP is expanded to a scalar (SX) graph, whose Jacobian and Hessian
    # evaluations are the cost of an IPOPT iteration.
    opts["expand"] = True
    if warm:
        # Near a previous solution of the same problem the barrier can start near
        # zero, the iterate on its bounds. The collision-avoidance problem starts
        # from a plan its new separation rows cut (their elastic slacks start at the
        # shortfall, their multipliers at zero): there a start on the bounds makes
        # IPOPT's steps collapse, and the barrier starts at avoidance_mu_init with
        # the iterate pushed as far inside.
        push = s.avoidance_mu_init if avoidance else 1e-9
        opts.update({
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": push,
            "ipopt.warm_start_slack_bound_push": push,
            "ipopt.warm_start_mult_bound_push": push,
            "ipopt.mu_init": s.avoidance_mu_init if avoidance else 1e-6,
        })
    return opts


def run_ipopt(solver: ca.Function, **args) -> tuple[dict, float, dict]:
    """One call of ``solver`` with ``args``: ``(output, wall time in s, IPOPT's statistics)``.
    IPOPT failures are in the statistics, never raised (``error_on_fail`` off)."""
    t0 = time.perf_counter()
    out = solver(**args)
    elapsed = time.perf_counter() - t0
    return out, elapsed, dict(solver.stats())


# ------------------------------------------------------------------ warm start
def fit_primal(v: np.ndarray, layout: VectorLayout, core: VectorLayout) -> np.ndarray:
    """A vector of ``layout`` from one of another NLP of the family: a vector of
    ``layout`` whole (a copy); otherwise its leading ``core`` blocks kept, the others
    zero."""
    v = np.asarray(v, dtype=float).ravel()
    return v.copy() if v.size == layout.size else layout.pack(core.unpack(v[:core.size]))


def fit_constraint_duals(lam_g: np.ndarray, layout: VectorLayout, landing: VectorLayout) -> np.ndarray:
    """Constraint multipliers of ``layout`` from those of ``layout`` (a copy) or of its
    leading ``landing`` blocks (eq. 11's rows; the others zero)."""
    if lam_g.size == layout.size:
        return np.array(lam_g, dtype=float)
    return layout.pack(landing.unpack(lam_g))


# --------------------------------------------------------------------- verdict
def terminal_met(miss: np.ndarray, settings: LandingSettings) -> bool:
    """Eq. 11's terminal conditions hold within ``terminal_tolerance_m`` (x-y distance and
    altitude) and ``terminal_tolerance_deg`` (heading): the miss ``p - n`` (4,), laid out
    as the state (:data:`~.transcription.STATE`), finite and inside them."""
    return bool(np.all(np.isfinite(miss)) and np.hypot(*miss[HORIZONTAL]) <= settings.terminal_tolerance_m
                and abs(miss[ALTITUDE]) <= settings.terminal_tolerance_m
                and abs(miss[STATE.index("psi")]) <= math.radians(settings.terminal_tolerance_deg))


def beta_condition(lam_term: np.ndarray, miss: np.ndarray, beta: float) -> bool:
    """The paper's exact-penalty condition ``beta > ||lambda||_inf`` (eq. 11) at a solution.

    At a solution of the penalised problem ``|lambda| <= beta`` always holds; the
    condition fails exactly where a terminal multiplier saturates at ``beta`` with a
    nonzero miss: the penalty is then inexact (``beta`` too small) or the condition is
    unreachable.
    """
    return bool(np.all((np.abs(lam_term) < beta * (1 - 1e-3)) | (np.abs(miss) < 1e-6)))
