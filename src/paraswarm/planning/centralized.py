"""The centralized baseline: all parafoils in one NLP (seed paper eq. 8, Table 3).

Every parafoil's discretised landing problem (eq. 11, same penalised terminal conditions
as eq. 25, so the comparison is like for like: :meth:`LandingOCP.nlp_function
<.landing.LandingOCP.nlp_function>`) is stacked into one NLP with the pairwise
separation constraints (eq. 4, written as eq. 24's rows, :func:`~.obstacles.ball_separation`,
the expression eq. 25 imposes) and the summed objective (eq. 7), solved by IPOPT with
the options of the settings (:func:`~.solve.ipopt_options`); each parafoil's part of the
solution gets eq. 11's verdict (:meth:`LandingOCP.result <.landing.LandingOCP.result>`).

Two ways of pairing the constraint in time:

* ``aligned=False`` (the paper's formulation): the i-th collocation point of one parafoil
  is paired with the i-th of the other. Their final times differ, so the two points are
  at different absolute times, and the constraint protects nothing in particular; the
  paper's Table 3 shows the result (43.55 m < d_s).
* ``aligned=True`` (beyond the paper): at each check time of parafoil i (absolute ``tau_c T_i``)
  the other parafoil's position at that same absolute time is its own collocation
  polynomial evaluated at ``sigma = tau_c T_i / T_j``, with ``sigma`` taken from the
  initial guess (the terminal altitude condition pins every ``T`` to its sink time;
  :attr:`CentralizedResult.max_time_shift_s` reports how far the final times moved, and
  the dense-clock check of the result is the measure). Checked both ways for every pair
  while both are airborne.

The result's separations are then measured on the dense 0.1 s clock like every plan.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .conflicts import ConflictReport, detect_conflicts
from .landing import LandingOCP, LandingSettings, LandingSolution
from .layout import VectorLayout
from .obstacles import ball_separation, demanded_distance, obstacle_positions
from .solve import ipopt_options, run_ipopt
from .trajectory import KinematicTrajectory
from .transcription import POSITION

__all__ = ["CentralizedResult", "plan_centralized"]


@dataclass
class CentralizedResult:
    """Result of :func:`plan_centralized` (plain data)."""

    solutions: list[LandingSolution]
    success: bool
    status: str
    iterations: int
    time_s: float
    build_time_s: float
    aligned: bool
    conflicts: ConflictReport
    max_time_shift_s: float = 0.0

    @property
    def total_control_energy(self) -> float:
        return float(sum(s.control_energy for s in self.solutions))


def plan_centralized(solutions: list[LandingSolution], d_s: float, aligned: bool = True,
                     settings: LandingSettings | None = None, max_time_s: float = 120.0,
                     max_iter: int = 3000, clock_dt: float = 0.1,
                     frozen: list[KinematicTrajectory] = ()) -> CentralizedResult:
    """Solve eq. 8 for all parafoils at once, starting from their independent plans.

    With ``frozen`` trajectories (beyond the paper), eq. 8 is posed for a cluster of
    parafoils alone: every parafoil of ``solutions`` also keeps eq. 24 against each
    frozen trajectory (the moving obstacles of eq. 25, at its check times on the
    absolute clock of its initial guess), which do not move.

    Parameters
    ----------
    solutions : list of LandingSolution
        Each parafoil's plan to its assigned point (problem and initial guess).
    d_s : float
        Safety distance, m.
    aligned : bool
        Pair the constraint on a common absolute clock (True) or by collocation index
        (False, the paper's formulation).
    settings : LandingSettings, optional
    max_time_s, max_iter : IPOPT limits (the baseline is slow; it must not hang).
    clock_dt : float
        Dense clock of the separation check of the result, s.
    frozen : list of KinematicTrajectory, optional
        Trajectories of the parafoils outside the problem, kept fixed (``aligned``
        only). The result's :attr:`CentralizedResult.conflicts` are among
        ``solutions`` and these together (the frozen ones last).
    """
    if not d_s > 0:
        raise ValueError(f"plan_centralized: d_s must be positive (m), got {d_s}")
    frozen = list(frozen)
    if frozen and not aligned:
        raise ValueError("plan_centralized: frozen trajectories need aligned=True (the common clock)")
    t_build = time.perf_counter()
    ocp = LandingOCP(settings)
    st = ocp.settings
    n = len(solutions)
    fg = ocp.nlp_function("vehicle")
    # The stacked NLP: every vehicle's w (ocp.w_layout) in turn; every vehicle's g, then the separation rows.
    vehicles = [f"vehicle[{i}]" for i in range(n)]
    w_layout = VectorLayout([(name, (ocp.n_w,)) for name in vehicles])
    W = [ca.MX.sym(f"w{i}", ocp.n_w) for i in range(n)]
    J, G = 0, []
    for i, sol in enumerate(solutions):
        f_i, g_i = fg(W[i], sol.problem.parameters(sol.psi_target))
        J += f_i
        G.append(g_i)
    X = [ca.reshape(W[i][ocp.w_layout.slice("X")], 4, ocp.n_nodes) for i in range(n)]
    T0 = [float(sol.w[ocp.w_layout.index("T")]) for sol in solutions]
    tau_c = ocp.checks.times(1.0)
    sep = []
    for i in range(n):
        for j in range(i + 1, n):
            if not aligned:  # the positions at the nodes after the (fixed) start, node by node
                sep.append(ball_separation(X[i][POSITION, 1:] - X[j][POSITION, 1:], d_s))
                continue
            for a, b in ((i, j), (j, i)):
                Xc = ocp.checks.positions(X[a])
                sigma0 = tau_c * T0[a] / T0[b]
                rows = np.flatnonzero(sigma0 <= 1.0)  # b still airborne in the initial guess
                if rows.size == 0:
                    continue
                # b's position at a's check time: its element polynomial at the initial
                # guess's sigma (a fixed linear map of b's nodes).
                pos_b = ca.mtimes(X[b][POSITION, :], ca.DM(ocp.collocation.interpolation_matrix(sigma0[rows])))
                diff = Xc[:, rows.tolist()] - pos_b
                # Same check points and demanded distance as eq. 25 (relative speeds
                # from the initial guess).
                ta = solutions[a].trajectory
                d_c = demanded_distance(ta, solutions[b].trajectory, ta.t0 + tau_c * T0[a], tau_c * T0[a], d_s, st)
                sep.append(ball_separation(diff, ca.DM(d_c[rows])))
    for a in range(n):  # eq. 24 against the frozen trajectories, as in eq. 25
        ta = solutions[a].trajectory
        times = ta.t0 + tau_c * T0[a]
        Xc = ocp.checks.positions(X[a])
        for tr in frozen:
            rows = np.flatnonzero(times <= tr.t_final)
            if rows.size == 0:
                continue
            d_c = demanded_distance(ta, tr, times, tau_c * T0[a], d_s, st)
            diff = Xc[:, rows.tolist()] - ca.DM(obstacle_positions(tr, times[rows], d_s).T)
            sep.append(ball_separation(diff, ca.DM(d_c[rows])))
    g = ca.vertcat(*G, *sep)
    g_layout = VectorLayout([*((name, (ocp.n_g,)) for name in vehicles), ("separation", (g.numel() - n * ocp.n_g,))])
    lbg = np.zeros(g_layout.size)
    ubg = g_layout.pack(separation=np.inf)
    w = w_layout.vertcat(dict(zip(vehicles, W)))
    opts = ipopt_options(st, avoidance=False, warm=False, sensitivities=False)
    opts.update({"ipopt.max_iter": int(max_iter), "ipopt.max_cpu_time": float(max_time_s)})
    solver = ca.nlpsol("centralized", "ipopt", {"x": w, "f": J, "g": g}, opts)
    bounds = [ocp.bounds(s.problem) for s in solutions]
    lbw = w_layout.pack({name: lb for name, (lb, _) in zip(vehicles, bounds)})
    ubw = w_layout.pack({name: ub for name, (_, ub) in zip(vehicles, bounds)})
    x0 = w_layout.pack({name: ocp.fit(s.w, s.problem, s.psi_target)  # eq. 11 blocks
                        for name, s in zip(vehicles, solutions)})
    build = time.perf_counter() - t_build
    res, elapsed, stats = run_ipopt(solver, x0=x0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    wv = np.asarray(res["x"]).ravel()
    lam_x = np.asarray(res["lam_x"]).ravel()
    lam_g = np.asarray(res["lam_g"]).ravel()
    out = []
    for name, sol in zip(vehicles, solutions):
        wi = wv[w_layout.slice(name)]
        part = {"x": wi, "f": float(fg(wi, sol.problem.parameters(sol.psi_target))[0]),
                "lam_x": lam_x[w_layout.slice(name)], "lam_g": lam_g[g_layout.slice(name)], "lam_p": np.zeros(0)}
        out.append(ocp.result(sol.problem, part, elapsed, sol.psi_target, stats))
    report = detect_conflicts([s.trajectory for s in out] + frozen, d_s, clock_dt,
                              [s.control_energy for s in out] + [np.inf] * len(frozen))
    return CentralizedResult(solutions=out, success=bool(stats.get("success", False)),
                             status=str(stats.get("return_status", "unknown")),
                             iterations=int(stats.get("iter_count", -1)), time_s=elapsed, build_time_s=build,
                             aligned=aligned, conflicts=report,
                             max_time_shift_s=float(max(abs(o.trajectory.duration - t) for o, t in zip(out, T0))))
