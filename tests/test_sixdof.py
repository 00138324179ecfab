"""6-DOF model (eq. 1-3) against independent truth.

* an independent NumPy transcription of the shared model document;
* closed-form power of the aerodynamic forces (lift and side force do no work);
* energy bookkeeping along a high-accuracy integration;
* the side force opposing sideslip; derivatives against finite differences;
* Galilean invariance of the air-relative apparent-mass form (rates and a held turn in wind).
"""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.models import ParafoilParams, SixDOF, controls_lr_to_sa, controls_sa_to_lr, dynamics_functions
from paraswarm.models.sixdof import sixdof_terms


# --------------------------------------------------------------------------- reference
def _skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def reference_rhs(x, ds, da, wind, P: ParafoilParams):
    """Independent NumPy transcription of docs/model.md."""
    phi, th, psi = x[3:6]
    v = x[6:9]
    w = x[9:12]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    # Rotation ground -> body as the product of elementary rotations R1(phi) R2(theta) R3(psi).
    R1 = np.array([[1, 0, 0], [0, cf, sf], [0, -sf, cf]])
    R2 = np.array([[ct, 0, -st], [0, 1, 0], [st, 0, ct]])
    R3 = np.array([[cp, sp, 0], [-sp, cp, 0], [0, 0, 1]])
    C = R1 @ R2 @ R3
    rdot = C.T @ v
    E = np.array([[1, sf * np.tan(th), cf * np.tan(th)], [0, cf, -sf], [0, sf / ct, cf / ct]])
    odot = E @ w
    va = v - C @ np.asarray(wind)
    V = np.linalg.norm(va)
    a = np.arctan2(va[2], va[0])
    b = np.arcsin(va[1] / V)
    q = 0.5 * P.rho * V**2
    ex = va / V
    ez = np.array([-np.sin(a), 0, np.cos(a)])
    ey = np.cross(ez, ex)  # completes the right-handed wind triad
    CD = P.C_D0 + P.C_Dalpha2 * a**2 + P.C_Ddeltas * ds
    CY = P.C_Ybeta * b
    CL = P.C_L0 + P.C_Lalpha * a + P.C_Ldeltas * ds
    Fa = q * P.S_p * (-CD * ex - CY * ey - CL * ez) - 0.5 * P.rho * V * P.S_s * P.C_Ds * va
    Fg = P.m * P.g * np.array([-st, ct * sf, ct * cf])
    Cl = P.C_lbeta * b + P.b / (2 * V) * (P.C_lp * w[0] + P.C_lr * w[2]) + P.C_ldeltaa * da
    Cm = P.C_m0 + P.C_malpha * a + P.c / (2 * V) * P.C_mq * w[1]
    Cn = P.C_nbeta * b + P.b / (2 * V) * (P.C_np * w[0] + P.C_nr * w[2]) + P.C_ndeltaa * da
    Ma = q * P.S_p * np.array([P.b * Cl, P.c * Cm, P.b * Cn])
    mu = np.radians(P.mu_deg)
    Pm = np.array([[np.cos(mu), 0, -np.sin(mu)], [0, 1, 0], [np.sin(mu), 0, np.cos(mu)]])
    ma = Pm.T @ np.diag([P.ma_x, P.ma_y, P.ma_z]) @ Pm
    Ja = Pm.T @ np.diag([P.Ja_x, P.Ja_y, P.Ja_z]) @ Pm
    J = np.diag([P.Jxx, P.Jyy, P.Jzz])
    r = _skew([P.r_ax, P.r_ay, P.r_az])
    W = _skew(w)
    I = np.eye(3)
    A = np.block([[P.m * I + ma, -ma @ r], [r @ ma, J + Ja - r @ ma @ r]])
    # the rigid body's momentum in the inertial velocity, the apparent mass's in v_am
    # (air-relative for am_air = 1), whose rate d/dt (C w) = -omega x C w in a steady wind
    Z = np.zeros((3, 3))
    B_rigid = np.block([[-W @ (P.m * I), Z], [Z, -W @ J]])
    B_app = np.block([[-W @ ma, W @ ma @ r], [-r @ W @ ma, -(W @ Ja - r @ W @ ma @ r)]])
    Cw = C @ np.asarray(wind)
    v_am = v - P.am_air * Cw
    frame = -P.am_air * np.concatenate([ma, r @ ma]) @ (W @ Cw)
    rhs = np.concatenate([Fa + Fg, Ma]) + B_rigid @ np.concatenate([v, w]) + B_app @ np.concatenate([v_am, w])
    sdot = np.linalg.solve(A, rhs + frame)
    return np.concatenate([[rdot[0], rdot[1], -rdot[2]], odot, sdot])


def random_state(rng, trim):
    x = trim.state.copy()
    x[0:3] = rng.uniform(-500, 500, 3) + [0, 0, 1000]
    x[3:6] += rng.uniform(-0.3, 0.3, 3)
    x[6:9] += rng.uniform(-3, 3, 3)
    x[9:12] += rng.uniform(-0.3, 0.3, 3)
    return x


# ------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("am_air", [0.0, 1.0])
def test_matches_independent_transcription(rng, trim050, am_air):
    params = ParafoilParams().dispersed(rng, 0.05)
    params = ParafoilParams(**{**params.as_dict(), "am_air": am_air})
    model = SixDOF(params)
    for _ in range(25):
        x = random_state(rng, trim050)
        ds = rng.uniform(0, 0.6)
        da = rng.uniform(-(1 - ds), 1 - ds)
        wind = rng.normal(0, 3, 3) + [3, 0, 0]
        ref = reference_rhs(x, ds, da, wind, params)
        got = model.rhs(x, controls_sa_to_lr([ds, da]), wind)
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(model.rhs_sa(x, [ds, da], wind), ref, rtol=1e-10, atol=1e-10)


def test_symbolic_and_numeric_agree(rng, trim050):
    model = SixDOF()
    xs, us, ws = ca.MX.sym("x", 12), ca.MX.sym("u", 2), ca.MX.sym("w", 3)
    fsym = ca.Function("fsym", [xs, us, ws], [model.symbolic_rhs(xs, us, ws)])
    for _ in range(10):
        x = random_state(rng, trim050)
        u = [0.3, 0.2]
        w = [3.0, 0.5, -0.4]
        np.testing.assert_allclose(np.asarray(fsym(x, u, w)).ravel(), model.rhs_sa(x, u, w), rtol=1e-12, atol=1e-12)


def test_jacobian_matches_finite_differences(trim050):
    f = dynamics_functions().f_sa
    p = ParafoilParams().to_vector()
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 2)
    jac = ca.Function("jacobian_fd_check", [x, u], [ca.jacobian(f(x, u, [3, 0, 0], p), ca.vertcat(x, u))])
    x0 = trim050.state + np.r_[0, 0, 1000, 0.05, 0.02, 0.3, 0.5, 0.4, -0.3, 0.02, -0.03, 0.04]
    u0 = np.array([0.5, 0.1])
    J = np.asarray(jac(x0, u0))
    z0 = np.concatenate([x0, u0])
    fd = np.zeros_like(J)
    for k in range(14):
        e = np.zeros(14)
        e[k] = 1e-6
        fp = np.asarray(f((z0 + e)[:12], (z0 + e)[12:], [3, 0, 0], p)).ravel()
        fm = np.asarray(f((z0 - e)[:12], (z0 - e)[12:], [3, 0, 0], p)).ravel()
        fd[:, k] = (fp - fm) / 2e-6
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6)


def test_aerodynamic_power_closed_form(rng, trim050):
    """Lift and side force are normal to v_a: only drag does work (wind axes exact)."""
    P = ParafoilParams()
    m = SixDOF(P)
    for _ in range(20):
        x = random_state(rng, trim050)
        ds = 0.4
        d = m.diagnostics(x, [ds, 0.1], [0, 0, 0])
        V, a = float(d["V"]), float(d["alpha"])
        drag = 0.5 * P.rho * V**2 * (P.S_p * (P.C_D0 + P.C_Dalpha2 * a**2 + P.C_Ddeltas * ds) + P.S_s * P.C_Ds)
        power = float(np.dot(d["F_aero"], x[6:9]))
        assert power == pytest.approx(-drag * V, rel=1e-12)


@pytest.mark.parametrize("v_side", [-4.0, -1.0, 1.0, 4.0])
def test_side_force_opposes_sideslip(trim050, v_side):
    m = SixDOF()
    x = trim050.state.copy()
    x[7] = v_side  # body lateral velocity: sideslip of its sign
    d = m.diagnostics(x, [0.5, 0.0], [0, 0, 0])
    assert np.sign(float(d["beta"])) == np.sign(v_side)
    assert float(d["F_aero"][1]) * v_side < 0  # lateral aerodynamic force restores


@pytest.mark.slow
def test_energy_bookkeeping_no_wind(trim050):
    """Mechanical energy lost = work of the aerodynamic forces and moments (+ the small
    gyroscopic power of eq. 2's apparent-mass terms), along a DOP853 integration."""
    P = ParafoilParams()
    f = dynamics_functions()
    p = P.to_vector()
    u = [0.3, 0.4]
    x0 = trim050.state + np.r_[0, 0, 1000, 0.1, 0.05, 0, 1.0, 1.5, -0.5, 0.05, 0.02, -0.03]

    def energy(x):
        d = f.diagnostics(x, u, np.zeros(3), p)
        A = np.asarray(d[6])
        s = x[6:12]
        return 0.5 * s @ A @ s + P.m * P.g * x[2]

    def rhs(t, z):
        x = z[:12]
        xd = np.asarray(f.f_sa(x, u, np.zeros(3), p)).ravel()
        d = f.diagnostics(x, u, np.zeros(3), p)
        s = x[6:12]
        p_aero = float(np.dot(np.asarray(d[3]).ravel(), s[:3]) + np.dot(np.asarray(d[5]).ravel(), s[3:]))
        p_gyro = float(np.dot(np.asarray(d[7]).ravel(), s))
        return np.concatenate([xd, [p_aero, p_gyro]])

    sol = solve_ivp(rhs, (0, 40), np.concatenate([x0, [0, 0]]), method="DOP853", rtol=1e-11, atol=1e-9)
    x1 = sol.y[:12, -1]
    w_aero, w_gyro = sol.y[12, -1], sol.y[13, -1]
    dE = energy(x1) - energy(x0)
    assert w_aero < 0  # the air takes energy out
    assert dE == pytest.approx(w_aero + w_gyro, rel=1e-8)
    # eq. 2's apparent-mass terms are nearly, not exactly, power-free.
    assert abs(w_gyro) < 1e-3 * abs(w_aero)


def test_apparent_mass_galilean_invariance(rng, trim050):
    """Air-relative form: the air-relative velocity's rate d/dt (v_B - C w) = v_B' -
    omega x C w and omega' are those of the same air-relative state in still air."""
    m = SixDOF()
    for _ in range(10):
        x = random_state(rng, trim050)
        w = rng.normal(0, 4, 3)
        va = np.asarray(ca.Function("C", [], [sixdof_terms(ca.DM(x), 0.0, 0.0, ca.DM(w), ca.DM(m.p))["va"]])()["o0"])
        x_rel = x.copy()
        x_rel[6:9] = va.ravel()  # same air-relative velocity, no wind
        a_wind = m.rhs_sa(x, [0.4, 0.1], w)[6:]
        a_still = m.rhs_sa(x_rel, [0.4, 0.1], [0, 0, 0])[6:]
        omega, Cw = x[9:12], x[6:9] - va.ravel()
        np.testing.assert_allclose(a_wind[:3] + np.cross(omega, Cw), a_still[:3], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a_wind[3:], a_still[3:], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("wind", [(3.0, 0.0, 0.0), (-4.0, 5.0, 1.0)])
def test_a_held_turn_in_a_uniform_wind_is_the_still_air_turn_drifted(trim050, wind):
    """Frame invariance along a trajectory: 60 s of a held turn in a steady uniform wind
    (high-accuracy integration) track the still-air turn moved by w t, with the same
    attitude and rates and the body velocity shifted by C w (the wind in body axes)."""
    m = SixDOF()
    u = [0.4, 0.6]  # delta_s, delta_a: a steady turn
    w = np.asarray(wind)
    x0_still = trim050.state.copy()
    x0_wind = x0_still.copy()
    C0 = _body_from_ground(x0_still[3:6])
    x0_wind[6:9] += C0 @ w
    kw = dict(method="DOP853", rtol=1e-11, atol=1e-9, dense_output=True)
    still = solve_ivp(lambda t, x: m.rhs_sa(x, u, (0, 0, 0)), (0, 60), x0_still, **kw)
    windy = solve_ivp(lambda t, x: m.rhs_sa(x, u, w), (0, 60), x0_wind, **kw)
    for t in (10.0, 30.0, 60.0):
        xs, xw = still.sol(t), windy.sol(t)
        drift = np.array([w[0], w[1], -w[2]]) * t  # ground axes z down; the state holds h up
        np.testing.assert_allclose(xw[0:3], xs[0:3] + drift, atol=1e-5)
        np.testing.assert_allclose(xw[3:6], xs[3:6], atol=1e-6)
        np.testing.assert_allclose(xw[6:9], xs[6:9] + _body_from_ground(xs[3:6]) @ w, atol=1e-6)
        np.testing.assert_allclose(xw[9:12], xs[9:12], atol=1e-6)
    assert abs(still.sol(60.0)[5] - x0_still[5]) > 3.0  # it turned (more than half a turn)


def _body_from_ground(att):
    phi, th, psi = att
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    R1 = np.array([[1, 0, 0], [0, cf, sf], [0, -sf, cf]])
    R2 = np.array([[ct, 0, -st], [0, 1, 0], [st, 0, ct]])
    R3 = np.array([[cp, sp, 0], [-sp, cp, 0], [0, 0, 1]])
    return R1 @ R2 @ R3


@pytest.mark.slow
def test_printed_form_tumbles_in_downdraft_air_relative_does_not():
    """Why the air-relative form is the default (see ParafoilParams.am_air)."""
    from paraswarm.scenario import load_scenario

    x0 = load_scenario("paper").initial_states()[3]
    wind = [1.5, 2.3, 5.0]
    out = {}
    for am in (0.0, 1.0):
        m = SixDOF(ParafoilParams(am_air=am))
        sol = solve_ivp(lambda t, x: m.rhs_sa(x, [0.5, 0.0], wind), (0, 4), x0, rtol=1e-9, atol=1e-9)
        out[am] = np.abs(sol.y[4]).max()
    assert out[1.0] < np.radians(25)  # settles (from 4.65 deg to a new trim)
    assert out[0.0] > np.radians(60)  # pitches through and tumbles


@pytest.mark.parametrize("bad", [(-0.1, 0.5), (0.5, 1.2), (np.nan, 0.2)])
def test_controls_outside_bounds_are_errors(trim050, bad):
    with pytest.raises(ValueError, match="delta"):
        SixDOF().rhs(trim050.state, bad, (0, 0, 0))


def test_bad_state_and_wind_are_errors(trim050):
    m = SixDOF()
    with pytest.raises(ValueError, match="state"):
        m.rhs(trim050.state[:10], (0.5, 0.5))
    with pytest.raises(ValueError, match="wind"):
        m.rhs(trim050.state, (0.5, 0.5), (1.0, np.inf, 0.0))


def test_control_transforms_roundtrip(rng):
    lr = rng.uniform(0, 1, (50, 2))
    sa = controls_lr_to_sa(lr)
    assert np.all(sa[:, 0] >= 0) and np.all(sa[:, 0] + np.abs(sa[:, 1]) <= 1 + 1e-12)  # eq. 3
    np.testing.assert_allclose(controls_sa_to_lr(sa), lr, atol=1e-15)


def test_ground_velocity_is_the_position_rate_of_eq_1():
    from paraswarm.models.sixdof import dynamics_functions, ground_velocity

    rng = np.random.default_rng(4)
    f = dynamics_functions().f_lr
    from paraswarm.models.params import ParafoilParams

    p = ParafoilParams().to_vector()
    for _ in range(5):
        x = np.concatenate([[0, 0, 500], rng.uniform(-0.4, 0.4, 3), [15, 1, 8], rng.uniform(-0.1, 0.1, 3)])
        xdot = np.asarray(f(x, [0.2, 0.3], [3.0, 0.0, 0.0], p)).ravel()
        np.testing.assert_allclose(ground_velocity(x), xdot[:3], rtol=1e-12, atol=1e-12)
