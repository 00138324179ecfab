"""The full-authority manoeuvres of the separation assurance, and their prediction.

Beyond the paper (:mod:`paraswarm.coordination.assurance` chooses among them). Each
candidate holds ``(delta_s, delta_a)`` from the next control period on, for the NMPC's
horizon (an advisory's NMPC flies it so), then straight flight at the trim: full and half
turns either way (``delta_a > 0`` pulls the right line: the heading grows), turns with
half brake, full brake, no brake and straight flight at the glide trim. Their
prediction is the NOMINAL 6-DOF model (eq. 1-2, the NMPC's eq. 28 interval: ``substeps``
RK4 steps per period) from the measured state in the known wind, the command in force
flown over the first period, as the vehicle will fly it, and the manoeuvre after it;
every candidate of a vehicle in one compiled call (a CasADi ``map``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..codegen import Evaluator, compiled
from ..models.params import ParafoilParams
from ..models.sixdof import POSITION, dynamics_functions, rk4_steps

__all__ = ["Manoeuvre", "ManoeuvrePredictor", "manoeuvres"]


@dataclass(frozen=True)
class Manoeuvre:
    """A held command ``u = (delta_s, delta_a)`` named for the advisories."""

    name: str
    u: tuple[float, float]


def manoeuvres(trim_brake: float) -> tuple[Manoeuvre, ...]:
    """The candidate set (the order is the tie-break: earlier wins), about the glide trim
    brake ``trim_brake``."""
    return (
        Manoeuvre("straight", (float(trim_brake), 0.0)),
        Manoeuvre("turn-right", (0.0, 1.0)),
        Manoeuvre("turn-left", (0.0, -1.0)),
        Manoeuvre("half-right", (0.0, 0.5)),
        Manoeuvre("half-left", (0.0, -0.5)),
        Manoeuvre("brake-right", (0.5, 0.5)),
        Manoeuvre("brake-left", (0.5, -0.5)),
        Manoeuvre("full-brake", (1.0, 0.0)),
        Manoeuvre("no-brake", (0.0, 0.0)),
    )


class ManoeuvrePredictor:
    """Positions of the nominal vehicle under each of ``M`` held commands.

    Parameters
    ----------
    params : ParafoilParams, optional
        The model (the nominal vehicle).
    period_s : float
        The control period ``T``, s.
    steps : int
        Periods predicted.
    substeps : int
        RK4 steps per period (the NMPC's).
    candidates : int
        ``M``, the commands predicted in one call.
    hold : int, optional
        Periods each command is held after the first; then ``after`` to the end
        (default: held to the end).
    after : (float, float)
        The command after the hold (straight flight at the glide trim).
    """

    def __init__(self, params: ParafoilParams | None = None, period_s: float = 1.0, steps: int = 25,
                 substeps: int = 4, candidates: int = 9, hold: int | None = None, after=(0.5, 0.0)):
        self.period_s, self.steps, self.candidates = float(period_s), int(steps), int(candidates)
        self.hold = self.steps if hold is None else int(hold)
        self.after = tuple(float(v) for v in after)
        f = dynamics_functions().f_sa
        pv = ca.DM((params or ParafoilParams()).to_vector())
        x, u, w = ca.SX.sym("x", 12), ca.SX.sym("u", 2), ca.SX.sym("w", 3)
        step = ca.Function("man_step", [x, u, w], [rk4_steps(f, x, u, w, pv, self.period_s / substeps, substeps)])
        x0, u0, um, wm = ca.MX.sym("x0", 12), ca.MX.sym("u0", 2), ca.MX.sym("um", 2), ca.MX.sym("w", 3)
        xs, out = step(x0, u0, wm), []
        out.append(xs[POSITION])
        ua = ca.DM(self.after)
        for k in range(1, self.steps):
            xs = step(xs, um if k <= self.hold else ua, wm)
            out.append(xs[POSITION])
        one = ca.Function("man_rollout", [x0, u0, um, wm], [ca.horzcat(*out)])
        mapped = one.map(self.candidates)
        x0s, u0s, ums, ws = (ca.MX.sym(n, k, self.candidates) for n, k in (("x0", 12), ("u0", 2), ("um", 2), ("w", 3)))
        self._fun = Evaluator(compiled(ca.Function("man_rollouts", [x0s, u0s, ums, ws],
                                                   [mapped(x0s, u0s, ums, ws)]), background=True))

    def predict(self, x0, u_now, commands, wind) -> np.ndarray:
        """``(M, steps, 3)`` positions ``(x, y, h)`` at ``t + l T``, ``l = 1..steps``: from
        the state ``x0`` at ``t``, ``u_now`` over the first period, then each of the
        ``commands`` ``(M, 2)`` (``(delta_s, delta_a)``) for ``hold`` periods, then the
        ``after`` command, in the constant ``wind`` (3,)."""
        U = np.asarray(commands, float).reshape(-1, 2)
        m = len(U)
        if m > self.candidates:
            raise ValueError(f"ManoeuvrePredictor: {m} commands for {self.candidates} candidates")
        Up = np.vstack([U, np.repeat(U[-1:], self.candidates - m, axis=0)]) if m < self.candidates else U
        M = self.candidates
        out = np.asarray(self._fun(np.tile(np.asarray(x0, float).reshape(12, 1), (1, M)),
                                   np.tile(np.asarray(u_now, float).reshape(2, 1), (1, M)), Up.T,
                                   np.tile(np.asarray(wind, float).reshape(3, 1), (1, M))))
        return np.stack([out[:, k * self.steps:(k + 1) * self.steps].T for k in range(m)])
