"""Parametric sensitivity of the landing NLP from its KKT system (seed paper eq. 14-17).

At a converged solution ``s* = (w*, lambda*)`` of eq. 11 with strict complementarity,
the KKT conditions (eq. 14) hold identically along the solution path, and their
derivative with respect to the landing point ``theta`` (eq. 15-16) is the linear system

    [ H_ff   J_f' ] [ dw_f      ]     [ -d(grad L)/dtheta ]
    [ J_f    0    ] [ dlambda_g ]  =  [ -dg/dtheta        ]

where ``H`` is the Hessian of the Lagrangian ``f + lambda_g' g``, ``J`` the constraint
Jacobian, and ``f`` the variables not held at an active bound (those have ``dw = 0``).
In eq. 11 ``theta`` enters only the terminal x, y conditions, linearly, so the right-hand
side is two unit vectors; with the reach rows (beyond the paper) it enters them too, and
the right-hand side is their derivative. Its solution is eq. 17's first-order change of
the primal-dual solution, and from it the Hessian of the optimal value (envelope
theorem: ``dJ*/dtheta = dL/dtheta``, ``-lambda_xy`` in eq. 11;
:meth:`LandingOCP.value_derivatives <paraswarm.planning.landing.LandingOCP.value_derivatives>`).

The matrix has a fixed sparsity for a given discretisation: active bounds are applied by
a numeric mask (rows and columns of held variables replaced by the identity), so its
structure, a band after reverse Cuthill-McKee ordering bordered by the final time and
the terminal altitude condition (whose coupling is global), is analysed once. Each
evaluation is then one CasADi call for the matrix entries and one LAPACK banded LU
(``dgbtrf``) with a small Schur complement for the border. CasADi's generic
solver-derivative path (``nlpsol.forward``) solves the same system:
``price_points(..., method="casadi")``, the tests' cross-check.

The unknowns of the system are laid out as ``[dw; dlambda_g]``
(:attr:`KKTSensitivity.layout`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from .layout import VectorLayout

__all__ = ["KKTSensitivity", "SensitivityError"]


class SensitivityError(RuntimeError):
    """The KKT matrix at a solution is singular (no strict complementarity or LICQ)."""


class KKTSensitivity:
    """Solution sensitivities of a :class:`~paraswarm.planning.landing.LandingOCP`.

    Parameters
    ----------
    ocp : LandingOCP
        The discretised eq. 11 (its NLP, :meth:`~paraswarm.planning.landing.LandingOCP.nlp_function`,
        is expanded to scalar form; the right-hand side comes from its
        :attr:`~paraswarm.planning.landing.LandingOCP.value_terms`).
    border_vars, border_rows : sequence of int
        Variables and constraint rows with global coupling, eliminated by a Schur
        complement instead of being put in the band (the final time ``T`` and the
        terminal altitude condition, which is dependent once ``T`` is fixed).

    Attributes
    ----------
    layout : VectorLayout
        The unknowns of the KKT system: ``dw`` (the NLP's variables), then
        ``dlambda_g`` (its constraint multipliers).
    """

    def __init__(self, ocp, border_vars, border_rows):
        n_w, n_g = ocp.n_w, ocp.n_g
        self.n_w, self.n_g = n_w, n_g
        self.layout = VectorLayout([("dw", (n_w,)), ("dlambda_g", (n_g,))])
        dual0 = self.layout["dlambda_g"].start  # the KKT row of constraint row 0
        fg = ocp.nlp_function().expand()
        w = ca.SX.sym("w", n_w)
        p = ca.SX.sym("p", ocp.p_layout.size)
        lam = ca.SX.sym("lam_g", n_g)
        free = ca.SX.sym("free", n_w)
        f, g = fg(w, p)
        H = ca.hessian(f + ca.dot(lam, g), w)[0]
        J = ca.jacobian(g, w)
        Df = ca.diag(free)
        self._value_terms = ocp.value_terms
        K = ca.blockcat([[ca.mtimes([Df, H, Df]) + ca.diag(1 - free), ca.mtimes(Df, J.T)],
                         [ca.mtimes(J, Df), ca.SX(n_g, n_g)]])
        self._sparsity = K.sparsity()
        # Entries only (structure is fixed): one dense output, no sparse conversion per call.
        self._entries = ca.Function("landing_kkt_entries", [w, p, lam, free], [K.nz[:]])
        n = self.layout.size
        self.n = n
        rows, cols = (np.asarray(a) for a in self._sparsity.get_triplet())
        border = np.array(sorted({*border_vars, *(dual0 + r for r in border_rows)}), dtype=int)
        keep = np.setdiff1d(np.arange(n), border)
        pattern = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        band = pattern[keep][:, keep]
        perm = reverse_cuthill_mckee(band.tocsr(), symmetric_mode=True)
        coo = band[perm][:, perm].tocoo()
        self.bandwidth = int(np.max(np.abs(coo.row - coo.col))) if coo.nnz else 0
        self._order = keep[perm]
        pos = np.full(n, -1)
        pos[self._order] = np.arange(len(self._order))
        bpos = np.full(n, -1)
        bpos[border] = np.arange(len(border))
        self._border = border
        in_band = (pos[rows] >= 0) & (pos[cols] >= 0)
        self._band_sel = np.flatnonzero(in_band)
        kl = ku = self.bandwidth
        self._kl = kl
        self._ab_shape = (2 * kl + ku + 1, len(self._order))
        self._ab_idx = (kl + ku + pos[rows[in_band]] - pos[cols[in_band]], pos[cols[in_band]])
        sel = (pos[rows] >= 0) & (bpos[cols] >= 0)
        self._B_sel, self._B_idx = np.flatnonzero(sel), (pos[rows[sel]], bpos[cols[sel]])
        sel = (bpos[rows] >= 0) & (pos[cols] >= 0)
        self._C_sel, self._C_idx = np.flatnonzero(sel), (bpos[rows[sel]], pos[cols[sel]])
        sel = (bpos[rows] >= 0) & (bpos[cols] >= 0)
        self._D_sel, self._D_idx = np.flatnonzero(sel), (bpos[rows[sel]], bpos[cols[sel]])

    @staticmethod
    def active_bounds(lam_w: np.ndarray) -> np.ndarray:
        """Variables held at a bound: a nonzero bound multiplier (clipped at the solve)."""
        lam_w = np.asarray(lam_w, dtype=float)
        scale = max(1.0, float(np.max(np.abs(lam_w), initial=0.0)))
        return np.abs(lam_w) > 1e-9 * scale

    def solve(self, w, p, lam_g, lam_w):
        """``(dw/dtheta, dlambda_g/dtheta)`` at a converged solution (eq. 16-17).

        Raises
        ------
        SensitivityError
            When the banded factorisation meets a singular pivot or the border's Schur
            complement is singular.
        """
        free = (~self.active_bounds(lam_w)).astype(float)
        nz = np.asarray(self._entries(w, p, lam_g, free)).ravel()
        ab = np.zeros(self._ab_shape)
        ab[self._ab_idx] = nz[self._band_sel]
        nb = len(self._border)
        m = len(self._order)
        Bm = np.zeros((m, nb))
        Bm[self._B_idx] = nz[self._B_sel]
        Cm = np.zeros((nb, m))
        Cm[self._C_idx] = nz[self._C_sel]
        D = np.zeros((nb, nb))
        D[self._D_idx] = nz[self._D_sel]
        kl = self._kl
        # Eq. 16's right-hand side, -d(grad L, g)/dtheta (rows of held variables zero).
        _, L_th_w, _, g_th = (np.asarray(v) for v in self._value_terms(w, p, lam_g))
        rhs = -np.vstack([free[:, None] * L_th_w.T, g_th])
        lu, piv, info = sla.lapack.dgbtrf(ab, kl, kl)
        if info != 0:
            raise SensitivityError(f"KKT matrix singular at pivot {info} (weakly active bound or degenerate solution)")
        k = rhs.shape[1]
        Y, info = sla.lapack.dgbtrs(lu, kl, kl, np.column_stack([rhs[self._order], Bm]), piv)
        y, Z = Y[:, :k], Y[:, k:]
        S = D - Cm @ Z
        try:
            xb = np.linalg.solve(S, rhs[self._border] - Cm @ y)
        except np.linalg.LinAlgError as exc:
            raise SensitivityError(f"KKT border singular: {exc}") from None
        out = np.empty((self.n, k))
        out[self._order] = y - Z @ xb
        out[self._border] = xb
        return out[self.layout.slice("dw")], out[self.layout.slice("dlambda_g")]
