"""The pieces the landing NLPs are built from: the transcription of eq. 10, eq. 11's terms,
eq. 24's rows (shared by eq. 25 and eq. 8) and the solve's options and verdict."""

import math

import casadi as ca
import numpy as np
import pytest

from paraswarm.models.kinematic import KIN_STATE_NAMES, KinematicModel
from paraswarm.planning.landing import LandingOCP, LandingProblem, LandingSettings
from paraswarm.planning.obstacles import (
    HALFSPACE_SCALE_M,
    ball_separation,
    halfspace_separation,
    obstacle_positions,
    separation_shortfall_m,
)
from paraswarm.planning.solve import beta_condition, ipopt_options, terminal_met
from paraswarm.planning.terms import control_energy, terminal_rows
from paraswarm.planning.trajectory import KinematicTrajectory
from paraswarm.planning.transcription import ALTITUDE, HORIZONTAL, POSITION, STATE, KinematicCollocation


def test_state_layout_names_the_kinematic_state():
    assert STATE.names == KIN_STATE_NAMES
    x = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(x[POSITION], x[[STATE.index("x"), STATE.index("y"), STATE.index("h")]])
    np.testing.assert_array_equal(x[HORIZONTAL], x[[STATE.index("x"), STATE.index("y")]])
    assert x[ALTITUDE] == x[STATE.index("h")]


@pytest.mark.parametrize("degree", [1, 3, 5])
def test_interpolation_matrix_is_the_collocation_polynomial(degree):
    col = KinematicCollocation(elements=4, degree=degree)
    rng = np.random.default_rng(degree)
    values = rng.normal(size=(col.n_nodes, 3))
    # at the node fractions: the node values themselves
    np.testing.assert_allclose(col.interpolation_matrix(col.node_fractions).T @ values, values, atol=1e-12)
    # between them: each element's polynomial through its own nodes
    sigma = rng.uniform(0.0, 1.0, 7)
    got = col.interpolation_matrix(sigma).T @ values
    for s, row in zip(sigma, got):
        k = min(int(s * 4), 3)
        np.testing.assert_allclose(row, col.basis.interpolate(values[col.basis.element_nodes(k)], s * 4 - k)[0],
                                   atol=1e-12)


def test_collocation_trajectory_is_the_nodes_on_the_absolute_clock():
    col = KinematicCollocation(elements=3, degree=2)
    X = np.arange(col.n_nodes * 4, dtype=float).reshape(col.n_nodes, 4)
    U = np.array([0.1, -0.2, 0.05])
    tr = col.trajectory(30.0, X, U, t0=5.0)
    np.testing.assert_allclose(tr.state(5.0 + col.node_times(30.0)), X, atol=1e-9)
    U[0] = 9.0  # the trajectory owns its controls
    assert tr.controls[0] == pytest.approx(0.1)


def test_the_landing_nlp_is_its_pieces():
    """The NLP's rows and cost at a point are the transcription's and eq. 11's terms'."""
    ocp = LandingOCP(LandingSettings(elements=5, degree=2))
    km = KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07, w_x=3.0, w_y=-1.0)
    problem = LandingProblem(x0=(10.0, -20.0, 600.0, 0.3), model=km, target=(50.0, 70.0), z_f=5.0)
    rng = np.random.default_rng(7)
    T, X, U = 58.0, rng.normal(size=(ocp.n_nodes, 4)) * 50.0, rng.normal(size=5) * 0.05
    sp, sn = rng.uniform(size=4), rng.uniform(size=4)
    w = ocp.w_layout.pack(T=T, X=X, U=U, p=sp, n=sn)
    P = ocp.parameters(problem, problem.psi_f)
    f, g = (np.asarray(v).ravel() for v in ocp.nlp_function()(w, P))
    parts = ocp.g_layout.unpack(g)
    rows = np.asarray(terminal_rows(ca.DM(X[-1]), ca.DM(P), ca.DM(sp), ca.DM(sn))).ravel()
    np.testing.assert_allclose(np.concatenate([parts["terminal_xy"], [parts["terminal_h"], parts["terminal_psi"]]]),
                               rows, rtol=1e-14)
    np.testing.assert_allclose(rows, X[-1] - [*problem.target, problem.z_f, problem.psi_f] - sp + sn, rtol=1e-12)
    R = float(control_energy(T / 5, ca.DM(U)))
    assert R == pytest.approx(T / 5 * np.sum(U ** 2), rel=1e-14)
    assert f[0] == pytest.approx(R + ocp.settings.beta * np.sum(sp + sn), rel=1e-12)
    col = ocp.collocation.equations(ca.DM(X.T), ca.DM(U), T / 5, ca.DM(P))
    np.testing.assert_allclose(parts["initial"], np.asarray(col[0]).ravel(), rtol=1e-14)
    np.testing.assert_allclose(parts["collocation"].ravel(), np.asarray(col[1]).ravel(), rtol=1e-12, atol=1e-12)


def test_eq24_rows_and_their_shortfall():
    d = np.array([50.0, 50.0, 40.0])
    diff = np.array([[30.0, 0.0, 0.0], [0.0, 60.0, 0.0], [0.0, 0.0, -40.0]]).T  # distances 30, 60, 40
    ball = np.asarray(ball_separation(ca.DM(diff), ca.DM(d))).ravel()
    np.testing.assert_allclose(ball, (np.array([30.0, 60.0, 40.0]) / d) ** 2 - 1.0, rtol=1e-14)
    assert separation_shortfall_m(ball, d, "ball") == pytest.approx(20.0, rel=1e-12)
    normals = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]).T
    half = np.asarray(halfspace_separation(ca.DM(normals), ca.DM(diff), ca.DM(d))).ravel()
    np.testing.assert_allclose(half * HALFSPACE_SCALE_M, [-20.0, 10.0, 0.0], atol=1e-12)
    assert separation_shortfall_m(half, d, "halfspace") == pytest.approx(20.0, rel=1e-12)
    assert separation_shortfall_m(ball[1:], d[1:], "ball") == 0.0


@pytest.mark.parametrize("form", ["ball", "halfspace"])
def test_eq25_rows_are_eq24_at_the_check_points(form):
    """Eq. 25's rows, at the trust region's centre, are eq. 24's expression of the offsets
    from the frozen trajectory at the check points (the expression eq. 8 imposes)."""
    ocp = LandingOCP(LandingSettings(elements=6, avoidance_form=form), n_obstacles=1)
    km = KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07, w_x=3.0, w_y=0.0)
    problem = LandingProblem(x0=(0.0, 0.0, 600.0, 0.0), model=km, target=(900.0, 0.0))
    w = ocp.fit(LandingOCP(LandingSettings(elements=6)).initial_guess(problem, 0.0), problem, 0.0)
    mine = ocp.trajectory(w, 0.0)
    other = KinematicTrajectory(0.0, mine.duration, mine.nodes + np.array([0.0, 30.0, 10.0, 0.0]),
                                mine.controls, mine.basis)
    T = mine.duration
    obs = ocp.obstacles.parameter_values([other], 0.0, 50.0, T, ocp.obstacles.trust_region.window, mine)
    P = ocp.parameters(problem, 0.0, obs)
    rows = np.asarray(ocp.separation_rows(w, P)).ravel()
    tau = ocp.checks.times(T)
    diff = (mine.state(tau)[:, :3] - obstacle_positions(other, tau, 50.0)).T
    lay = ocp.obstacles.parameters
    demand = obs[lay.slice("demand[0]")]
    if form == "ball":
        expected = ball_separation(ca.DM(diff), ca.DM(demand))
    else:
        expected = halfspace_separation(ca.DM(obs[lay.slice("normals[0]")].reshape(-1, 3).T), ca.DM(diff),
                                        ca.DM(demand))
    np.testing.assert_allclose(rows, np.asarray(expected).ravel(), atol=1e-9)
    assert ocp.shortfall_m(w, P) > 0.0  # 30 m apart, 50 m demanded


def test_ipopt_options_follow_the_settings():
    s = LandingSettings(max_iter=123, avoidance_max_iter=45, tol=1e-7, avoidance_tol=1e-5, max_cpu_time=2.5,
                        avoidance_mu_init=0.3)
    plain = ipopt_options(s, avoidance=False, warm=False)
    assert (plain["ipopt.max_iter"], plain["ipopt.tol"], plain["ipopt.max_cpu_time"]) == (123, 1e-7, 2.5)
    assert plain["calc_lam_p"] and plain["clip_inactive_lam"] and plain["sens_linsol"] == "mumps"
    assert "ipopt.warm_start_init_point" not in plain
    avoid = ipopt_options(s, avoidance=True, warm=True)
    assert (avoid["ipopt.max_iter"], avoid["ipopt.tol"]) == (45, 1e-5)
    assert avoid["ipopt.mu_init"] == avoid["ipopt.warm_start_bound_push"] == 0.3
    assert ipopt_options(s, avoidance=False, warm=True)["ipopt.mu_init"] < 0.3
    bare = ipopt_options(s, avoidance=False, warm=False, sensitivities=False)
    assert not bare["calc_lam_p"] and "clip_inactive_lam" not in bare and "sens_linsol" not in bare
    assert {k: v for k, v in plain.items() if k not in bare} == {"clip_inactive_lam": True, "sens_linsol": "mumps"}
    ocp = LandingOCP(LandingSettings(elements=4, max_iter=77), n_obstacles=1)
    assert ocp.options(warm=False)["ipopt.max_iter"] == ocp.settings.avoidance_max_iter


def test_the_verdict_tolerances_and_the_exact_penalty_condition():
    s = LandingSettings(terminal_tolerance_m=5.0, terminal_tolerance_deg=2.0)
    assert terminal_met(np.array([3.0, 3.9, -4.9, math.radians(1.9)]), s)
    assert not terminal_met(np.array([3.0, 4.1, 0.0, 0.0]), s)  # 5.08 m horizontally
    assert not terminal_met(np.array([0.0, 0.0, 5.1, 0.0]), s)
    assert not terminal_met(np.array([0.0, 0.0, 0.0, math.radians(2.1)]), s)
    assert not terminal_met(np.array([np.nan, 0.0, 0.0, 0.0]), s)
    beta = 10.0
    assert beta_condition(np.array([9.0, -9.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.0]), beta)
    assert beta_condition(np.array([10.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.0]), beta)  # no miss
    assert not beta_condition(np.array([10.0, 0.0, 0.0, 0.0]), np.array([0.5, 0.0, 0.0, 0.0]), beta)
