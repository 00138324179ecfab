"""The 6-DOF parafoil-payload dynamics with apparent mass (seed paper eq. 1-3).

The equations are written exactly once, symbolically with CasADi, in
:func:`sixdof_terms`; everything else (the truth simulator, the trim solver, the NMPC
of the control layer, the tests) consumes the compiled functions built from it by
:func:`dynamics_functions`, or re-uses the symbolic expression through
:meth:`SixDOF.symbolic_rhs`.

State (12): ``x = [x, y, h, phi, theta, psi, u, v, w, p, q, r]``: position in the
ground frame with ``h`` the altitude (up), Euler angles 3-2-1 (rad), body velocity
(m/s) and body rates (rad/s). Ground frame: origin at the landing-area centre, x along
the known constant wind, third axis down for every rotation.

Controls: the vehicle takes the trailing-edge deflections ``(delta_l, delta_r)`` in
``[0, 1]``; the model is written in the equivalent ``delta_s = min(delta_l, delta_r)``,
``delta_a = delta_r - delta_l`` with ``0 <= delta_s``, ``delta_s +- delta_a <= 1``
(eq. 3).

Wind: a 3-vector in ground axes (x along the known wind, y, z down), constant wind plus
turbulence, entering through the air-relative velocity ``v_a = v_B - C w``.

Note on the wind axes: the wind-to-body rotation used here keeps the drag exactly along
``-v_a`` (``e_x = v_a / V``) and the side force along ``e_y`` orthogonal to it. The
published simulator of reference [23] carries the opposite sign on the ``sin(beta)``
terms, which turns part of the drag sideways; straight-glide trim is the same either way.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import casadi as ca
import numpy as np

from .params import PARAM_NAMES, ParafoilParams

__all__ = [
    "SixDOF",
    "STATE_NAMES",
    "N_STATE",
    "state_index",
    "KINEMATIC_STATE",
    "POSITION",
    "BODY_VELOCITY",
    "sixdof_terms",
    "dynamics_functions",
    "controls_lr_to_sa",
    "controls_sa_to_lr",
    "check_controls_lr",
    "rk4_steps",
    "ground_velocity",
]

STATE_NAMES: tuple[str, ...] = ("x", "y", "h", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
N_STATE = 12
_CONTROL_TOL = 1e-9


def state_index(*names: str) -> list[int]:
    """Indices of the named components in the 12-state vector (:data:`STATE_NAMES`)."""
    try:
        return [STATE_NAMES.index(n) for n in names]
    except ValueError:
        raise ValueError(f"state_index: the states are {', '.join(STATE_NAMES)}; got {names}") from None


#: The kinematic model's state ``(x, y, h, psi)`` (eq. 10) within the 6-DOF state.
KINEMATIC_STATE = state_index("x", "y", "h", "psi")
#: The position ``(x, y, h)``, m.
POSITION = state_index("x", "y", "h")
#: The body-frame velocity ``(u, v, w)``, m/s.
BODY_VELOCITY = state_index("u", "v", "w")


def _skew(a):
    """Cross-product matrix ``[a x]`` of a 3-vector (CasADi)."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def ground_to_body(phi, theta, psi):
    """Direction-cosine matrix ``C_R^B`` (ground to body), Euler 3-2-1 (eq. 1)."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(ct * cp, ct * sp, -st),
        ca.horzcat(sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
        ca.horzcat(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct),
    )


def ground_velocity(x) -> np.ndarray:
    """Rates ``(x', y', h')`` of states ``x`` (..., 12), m/s: eq. 1's ``C_R^B^T v_B`` with
    the altitude rate the negative of the down component (NumPy, vectorised)."""
    x = np.asarray(x, dtype=float)
    phi, theta, psi = x[..., 3], x[..., 4], x[..., 5]
    u, v, w = x[..., 6], x[..., 7], x[..., 8]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    xd = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
    yd = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
    zd = -st * u + sf * ct * v + cf * ct * w
    return np.stack([xd, yd, -zd], axis=-1)


class _P:
    """Attribute access to the symbolic parameter vector by name."""

    def __init__(self, p):
        self._p = p
        self._idx = {n: i for i, n in enumerate(PARAM_NAMES)}

    def __getattr__(self, name):
        return self._p[self._idx[name]]


def sixdof_terms(x, delta_s, delta_a, wind, p) -> dict:
    """Symbolic 6-DOF model: state derivative and the intermediate quantities.

    Implements eq. 1 (kinematics), eq. 2 (apparent-mass rigid-body dynamics, with the
    seed's extra term C = 0 for this vehicle) and the aerodynamic build-up of
    ``docs/model.md``.

    Parameters
    ----------
    x : casadi.SX or casadi.MX
        State, 12x1.
    delta_s, delta_a : casadi scalar
        Symmetric and asymmetric deflection (eq. 3 variables).
    wind : casadi 3x1
        Wind velocity in ground axes (x along the known wind, z down), m/s.
    p : casadi vector
        Parameter vector in the order of :data:`paraswarm.models.params.PARAM_NAMES`.

    Returns
    -------
    dict
        ``xdot`` (12x1) and diagnostics ``V``, ``alpha``, ``beta``, ``F_aero``,
        ``F_grav``, ``M_aero`` (body axes), ``A``, ``Bs`` (the ``B [v; omega]`` term).
    """
    P = _P(p)
    phi, theta, psi = x[3], x[4], x[5]
    vB = x[6:9]
    om = x[9:12]
    pr, qr, rr = x[9], x[10], x[11]

    C = ground_to_body(phi, theta, psi)

    # eq. 1: position rate in the down-pointing ground frame; altitude is its negative z.
    rdot = C.T @ vB
    # eq. 1: Euler-angle rates, C_omega omega_B (3-2-1).
    tt = ca.tan(theta)
    phidot = pr + (qr * ca.sin(phi) + rr * ca.cos(phi)) * tt
    thetadot = qr * ca.cos(phi) - rr * ca.sin(phi)
    psidot = (qr * ca.sin(phi) + rr * ca.cos(phi)) / ca.cos(theta)

    # Air-relative velocity and aerodynamic angles.
    va = vB - C @ wind
    ua, vva, wa = va[0], va[1], va[2]
    V = ca.sqrt(ua**2 + vva**2 + wa**2)
    alpha = ca.atan2(wa, ua)
    beta = ca.asin(vva / V)
    qbar = 0.5 * P.rho * V**2
    ca_, sa_ = ca.cos(alpha), ca.sin(alpha)
    cb, sb = ca.cos(beta), ca.sin(beta)
    e_x = ca.vertcat(ca_ * cb, sb, sa_ * cb)  # = v_a / V: drag exactly opposes v_a
    e_y = ca.vertcat(-ca_ * sb, cb, -sa_ * sb)
    e_z = ca.vertcat(-sa_, 0, ca_)

    C_D = P.C_D0 + P.C_Dalpha2 * alpha**2 + P.C_Ddeltas * delta_s
    C_Y = P.C_Ybeta * beta
    C_L = P.C_L0 + P.C_Lalpha * alpha + P.C_Ldeltas * delta_s
    F_canopy = qbar * P.S_p * (-C_D * e_x - C_Y * e_y - C_L * e_z)
    F_payload = -0.5 * P.rho * V * P.S_s * P.C_Ds * va
    F_aero = F_canopy + F_payload
    F_grav = P.m * P.g * ca.vertcat(-ca.sin(theta), ca.cos(theta) * ca.sin(phi), ca.cos(theta) * ca.cos(phi))

    C_l = P.C_lbeta * beta + P.b / (2 * V) * (P.C_lp * pr + P.C_lr * rr) + P.C_ldeltaa * delta_a
    C_m = P.C_m0 + P.C_malpha * alpha + P.c / (2 * V) * P.C_mq * qr
    C_n = P.C_nbeta * beta + P.b / (2 * V) * (P.C_np * pr + P.C_nr * rr) + P.C_ndeltaa * delta_a
    M_aero = qbar * P.S_p * ca.vertcat(P.b * C_l, P.c * C_m, P.b * C_n)

    # Apparent mass and inertia, canopy axes rotated into the body by the rigging angle mu.
    mu = P.mu_deg * np.pi / 180.0
    cm, sm = ca.cos(mu), ca.sin(mu)
    Pmu = ca.vertcat(ca.horzcat(cm, 0, -sm), ca.horzcat(0, 1, 0), ca.horzcat(sm, 0, cm))
    ma = Pmu.T @ ca.diag(ca.vertcat(P.ma_x, P.ma_y, P.ma_z)) @ Pmu
    Ja = Pmu.T @ ca.diag(ca.vertcat(P.Ja_x, P.Ja_y, P.Ja_z)) @ Pmu
    J = ca.diag(ca.vertcat(P.Jxx, P.Jyy, P.Jzz))
    ra = _skew(ca.vertcat(P.r_ax, P.r_ay, P.r_az))
    W = _skew(om)
    I3 = ca.DM.eye(3)

    # eq. 2: A [v'; w'] = [F_a + F_g; M_a] + B [v; w]  (+ C, zero here)
    A11 = P.m * I3 + ma
    A12 = -ma @ ra
    A21 = ra @ ma
    A22 = J + Ja - ra @ ma @ ra
    B11 = -W @ (P.m * I3 + ma)
    B12 = W @ ma @ ra
    B21 = -ra @ W @ ma
    B22 = -(W @ (J + Ja) - ra @ W @ ma @ ra)
    A = ca.vertcat(ca.horzcat(A11, A12), ca.horzcat(A21, A22))
    Bm = ca.vertcat(ca.horzcat(B11, B12), ca.horzcat(B21, B22))
    # Velocity the apparent mass sees: air-relative (am_air = 1) or inertial as in the
    # seed's eq. 2 literally (am_air = 0); identical in still air.
    Cw = C @ wind
    v_am = vB - P.am_air * Cw
    s = ca.vertcat(v_am, om)
    Bs = Bm @ s
    rhs = ca.vertcat(F_aero + F_grav, M_aero) + Bs
    sdot = ca.solve(A, rhs)
    # Air-relative form (beyond the paper): eq. 2 solved for the air-relative rates
    # d/dt (v_B - C w) and omega'; with the wind steady in ground axes, d/dt (C w) =
    # -omega x C w, so v_B' = v_a' - omega x C w. This makes the model Galilean invariant:
    # in a uniform wind every state relative to the air is the still-air one and the
    # track is the still-air track drifted by the wind. The wind's own rate along the
    # path (gusts, shear) is left out of the apparent-mass term (m_a w', some 20 N).
    sdot = ca.vertcat(sdot[0:3] - P.am_air * ca.cross(om, Cw), sdot[3:6])

    xdot = ca.vertcat(rdot[0], rdot[1], -rdot[2], phidot, thetadot, psidot, sdot)
    return dict(
        xdot=xdot,
        V=V,
        alpha=alpha,
        beta=beta,
        F_aero=F_aero,
        F_grav=F_grav,
        M_aero=M_aero,
        A=A,
        Bs=Bs,
        va=va,
    )


class DynamicsFunctions(NamedTuple):
    """Compiled CasADi functions of the one symbolic model."""

    f_sa: ca.Function  # (x[12], u_sa[2] = (delta_s, delta_a), wind[3], p) -> xdot[12]
    f_lr: ca.Function  # (x[12], u_lr[2] = (delta_l, delta_r), wind[3], p) -> xdot[12]
    diagnostics: ca.Function  # (x, u_sa, wind, p) -> V, alpha, beta, F_aero, F_grav, M_aero, A, Bs


@lru_cache(maxsize=1)
def dynamics_functions() -> DynamicsFunctions:
    """Build (once per process) the CasADi functions of the 6-DOF model."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", 2)
    w = ca.SX.sym("wind", 3)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    t = sixdof_terms(x, u[0], u[1], w, p)
    f_sa = ca.Function("sixdof_sa", [x, u, w, p], [t["xdot"]], ["x", "u_sa", "wind", "p"], ["xdot"])
    ulr = ca.SX.sym("u_lr", 2)
    ds = ca.fmin(ulr[0], ulr[1])
    da = ulr[1] - ulr[0]
    f_lr = ca.Function(
        "sixdof_lr", [x, ulr, w, p], [f_sa(x, ca.vertcat(ds, da), w, p)], ["x", "u_lr", "wind", "p"], ["xdot"]
    )
    names = ["V", "alpha", "beta", "F_aero", "F_grav", "M_aero", "A", "Bs"]
    diag = ca.Function("sixdof_diag", [x, u, w, p], [t[n] for n in names], ["x", "u_sa", "wind", "p"], names)
    return DynamicsFunctions(f_sa, f_lr, diag)


def rk4_steps(f, x, u, wind, p, h, substeps: int):
    """``substeps`` classical RK4 steps of size ``h`` of ``xdot = f(x, u, wind, p)``
    with control and wind held (symbolic; the discretisation the simulator and the NMPC
    share)."""
    for _ in range(substeps):
        k1 = f(x, u, wind, p)
        k2 = f(x + h / 2 * k1, u, wind, p)
        k3 = f(x + h / 2 * k2, u, wind, p)
        k4 = f(x + h * k3, u, wind, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def controls_lr_to_sa(u_lr):
    """``(delta_l, delta_r)`` to ``(delta_s, delta_a)`` (eq. 3 definitions); works row-wise."""
    u = np.asarray(u_lr, dtype=float)
    return np.stack([np.minimum(u[..., 0], u[..., 1]), u[..., 1] - u[..., 0]], axis=-1)


def controls_sa_to_lr(u_sa):
    """``(delta_s, delta_a)`` to ``(delta_l, delta_r)``: the lower side sits at delta_s."""
    u = np.asarray(u_sa, dtype=float)
    ds, da = u[..., 0], u[..., 1]
    return np.stack([ds + np.maximum(-da, 0.0), ds + np.maximum(da, 0.0)], axis=-1)


def check_controls_lr(u_lr, what: str = "controls") -> np.ndarray:
    """Validate deflections ``(delta_l, delta_r)`` lie in [0, 1]; raise otherwise.

    Controls outside their bounds are an error, never clipped silently.
    """
    u = np.asarray(u_lr, dtype=float)
    if u.shape[-1] != 2:
        raise ValueError(f"{what}: expected (delta_l, delta_r) pairs, got shape {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"{what}: deflections (delta_l, delta_r) must be finite, got {u.tolist()}")
    if np.any(u < -_CONTROL_TOL) or np.any(u > 1.0 + _CONTROL_TOL):
        raise ValueError(
            f"{what}: deflections (delta_l, delta_r) must lie in [0, 1] (delta_max = 1), got {u.tolist()}"
        )
    return u


class SixDOF:
    """One parafoil's 6-DOF dynamics, NumPy-callable and symbolically reusable.

    Parameters
    ----------
    params : ParafoilParams, optional
        The vehicle; nominal parameters when omitted.

    Examples
    --------
    >>> m = SixDOF()
    >>> xdot = m.rhs(x, (0.76, 0.76), (3.0, 0.0, 0.0))  # doctest: +SKIP
    """

    def __init__(self, params: ParafoilParams | None = None):
        self.params = params if params is not None else ParafoilParams()
        self.p = self.params.to_vector()
        self._fun = dynamics_functions()

    # ----------------------------------------------------------------- numeric
    def rhs(self, x, u, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
        """State derivative for deflections ``u = (delta_l, delta_r)`` (eq. 1-2).

        Parameters
        ----------
        x : array_like, shape (12,)
            State ``[x, y, h, phi, theta, psi, u, v, w, p, q, r]`` (SI, rad).
        u : array_like, shape (2,)
            ``(delta_l, delta_r)`` in [0, 1]; out-of-bounds values raise ``ValueError``.
        wind : array_like, shape (3,)
            Wind in ground axes (x along the known wind, y, z down), m/s.
        """
        x = self._check_state(x)
        u = check_controls_lr(u)
        w = self._check_wind(wind)
        return np.asarray(self._fun.f_lr(x, u, w, self.p)).ravel()

    def rhs_sa(self, x, u_sa, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
        """State derivative for ``u_sa = (delta_s, delta_a)`` satisfying eq. 3."""
        x = self._check_state(x)
        u_sa = np.asarray(u_sa, dtype=float).ravel()
        check_controls_lr(controls_sa_to_lr(u_sa), "controls (delta_s, delta_a)")
        w = self._check_wind(wind)
        return np.asarray(self._fun.f_sa(x, u_sa, w, self.p)).ravel()

    def diagnostics(self, x, u_sa, wind=(0.0, 0.0, 0.0)) -> dict[str, np.ndarray]:
        """Airspeed, angles, forces and moments at a point (for analysis and tests)."""
        out = self._fun.diagnostics(np.asarray(x, float), np.asarray(u_sa, float), np.asarray(wind, float), self.p)
        names = self._fun.diagnostics.name_out()
        return {n: np.asarray(v).squeeze() for n, v in zip(names, out)}

    # ---------------------------------------------------------------- symbolic
    def symbolic_rhs(self, x, u_sa, wind):
        """The same dynamics as a CasADi expression with this vehicle's parameters.

        For optimal-control consumers (NMPC): ``x`` (12), ``u_sa = (delta_s, delta_a)``
        and ``wind`` (3) may be SX or MX symbols.
        """
        return self._fun.f_sa(x, u_sa, wind, ca.DM(self.p))

    # ---------------------------------------------------------------- checking
    @staticmethod
    def _check_state(x) -> np.ndarray:
        x = np.asarray(x, dtype=float).ravel()
        if x.size != N_STATE:
            raise ValueError(f"state: expected {N_STATE} values {STATE_NAMES}, got {x.size}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"state: values must be finite, got {x.tolist()}")
        return x

    @staticmethod
    def _check_wind(w) -> np.ndarray:
        w = np.asarray(w, dtype=float).ravel()
        if w.size != 3 or not np.all(np.isfinite(w)):
            raise ValueError(f"wind: expected 3 finite values in ground axes (x, y, down), got {w.tolist()}")
        return w
