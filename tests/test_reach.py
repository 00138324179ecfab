"""Energy management: eq. 11's reach rows (beyond the paper) against independent truth:
the reach disc of eq. 10 computed from the plan's own nodes, re-solves of the landing
problem for its prices, quadrature of Dryden's sigma_u for the margin."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad

from paraswarm.coordination.guidance import REACH_FINAL_M, reach_margin
from paraswarm.models import KinematicModel
from paraswarm.planning.landing import REACH_SMOOTHING_M, WIND_KNOTS, LandingOCP, LandingProblem, LandingSettings
from paraswarm.planning.pricing import price_points
from paraswarm.settings import Settings
from paraswarm.wind.dryden import intensities

#: A vehicle well upwind-abeam of its point in a strong wind: the plain plan drifts far
#: downwind of the point before flying back into the wind.
MODEL = KinematicModel(v_h=15.0, v_d=10.0, psi_dot_max=0.2, w_x=6.0)
START = (-600.0, 300.0, 1000.0, 0.0)


def _margin(h):
    """A margin of 0.25 m per metre above 200 m (m)."""
    return 0.25 * np.maximum(np.asarray(h) - 200.0, 0.0)


@pytest.fixture(scope="module")
def reach_ocp():
    return LandingOCP(LandingSettings(reach_weight=0.03))


@pytest.fixture(scope="module")
def plain_ocp():
    return LandingOCP()


@pytest.fixture(scope="module")
def problem():
    return LandingProblem(x0=START, model=MODEL, target=(0.0, 0.0)).with_reach(_margin)


@pytest.fixture(scope="module")
def kept(reach_ocp, problem):
    return reach_ocp.solve_best_branch(problem)


def _disc_rows(sol, ocp, wind_at=None):
    """The reach rows recomputed from the plan: the time from each row's node to the
    ground at the model's sink, the wind drift over the descent below it (``wind_at(h)
    -> (2,)`` along the plan's height fractions, default the model's constant wind) by
    adaptive quadrature, the point's distance from the drifted node against v_h times the
    time left less the margin at the node's height."""
    tr, prob = sol.trajectory, sol.problem
    m = prob.model
    times = tr.t0 + ocp.node_times(tr.duration)
    out = []
    for i in ocp.reach_nodes:
        t_i = times[i]
        p = tr.state(t_i)[0]
        left = (p[2] - prob.z_f) / m.v_d
        if wind_at is None:
            drift = np.array([m.w_x, m.w_y]) * left
        else:  # the wind the collocation meets at a node: at the node's fraction of the descent
            span = prob.x0[2] - prob.z_f
            f_i = (t_i - tr.t0) / tr.duration
            mean = np.array([quad(lambda f, k=k: wind_at(prob.x0[2] - span * f)[k], f_i, 1.0, limit=200)[0]
                             for k in (0, 1)]) / (1.0 - f_i)
            drift = mean * left
        d = np.hypot(*(np.asarray(prob.target) - p[:2] - drift))
        h = prob.z_f + (prob.x0[2] - prob.z_f) * (1.0 - (t_i - tr.t0) / tr.duration)
        out.append(np.hypot(d, REACH_SMOOTHING_M) - m.v_h * left + _margin_at(prob, h))
    return np.array(out)


def _margin_at(prob, h):
    """The problem's margin, linearly interpolated between its knots, at height ``h``."""
    return float(np.interp(h, prob.knot_heights, prob.reach))


def test_the_paper_nlp_has_no_reach_rows(plain_ocp, reach_ocp):
    assert len(plain_ocp.reach_nodes) == 0
    assert "reach" not in plain_ocp.g_layout and "reach_excess" not in plain_ocp.w_layout
    K, d = reach_ocp.settings.elements, reach_ocp.settings.degree
    np.testing.assert_array_equal(reach_ocp.reach_nodes, np.arange(1, K) * d)
    assert reach_ocp.g_layout["reach"].size == K - 1


def test_the_rows_are_the_reach_disc_of_the_plan(reach_ocp, kept):
    """In a constant wind, the rows equal the reach disc recomputed from the plan's own
    states, times and margin."""
    rows = reach_ocp.reach_rows(kept.w, kept.problem, kept.psi_target)
    np.testing.assert_allclose(rows, _disc_rows(kept, reach_ocp), atol=1e-6)


def test_the_rows_meet_the_wind_by_height(reach_ocp, problem):
    """In a wind that grows and turns with height, the rows' drift (trapezoid over the
    nodes) is the integral of that wind along the plan's descent to within 2 m."""
    def wind_at(h):
        h = np.atleast_1d(np.asarray(h, dtype=float))
        speed = 2.0 + 6.0 * (np.maximum(h, 0.0) / 1000.0) ** 0.5
        turn = np.radians(40.0) * h / 1000.0
        return np.column_stack([speed * np.cos(turn), speed * np.sin(turn)]).squeeze()

    prob = problem.with_profile(lambda h: np.atleast_2d(wind_at(h)), base=[MODEL.w_x, MODEL.w_y])
    sol = reach_ocp.solve_best_branch(prob)
    assert sol.success
    rows = reach_ocp.reach_rows(sol.w, sol.problem, sol.psi_target)
    np.testing.assert_allclose(rows, _disc_rows(sol, reach_ocp, wind_at), atol=2.0)


def test_a_kept_plan_keeps_its_margin_where_the_plain_one_does_not(reach_ocp, plain_ocp, problem, kept):
    plain = plain_ocp.solve_best_branch(problem)
    assert plain.success and kept.success
    assert kept.reach_shortfall_m < 1e-6
    rows = reach_ocp.reach_rows(kept.w, problem, kept.psi_target)
    assert np.max(rows) < 1e-5 and np.sum(rows > -1e-3) >= 1  # feasible, and the margin binds
    # the plain plan, measured by the same rows, leaves the shrunk disc
    plain_rows = reach_ocp.reach_rows(plain.w, problem, plain.psi_target)
    assert np.max(plain_rows) > 20.0
    # keeping the margin keeps the vehicle nearer its point downwind, and costs control energy
    assert np.max(kept.trajectory.nodes[:, 0]) < np.max(plain.trajectory.nodes[:, 0]) - 20.0
    assert kept.control_energy > plain.control_energy


def test_an_unreachable_margin_is_a_reported_shortfall_not_a_failure(reach_ocp):
    """From a start whose point is inside the plain reach disc but not the shrunk one the
    rows are elastic: the plan still lands on its point and reports the shortfall."""
    prob = LandingProblem(x0=(700.0, 150.0, 1000.0, 2.8), model=MODEL, target=(0.0, 0.0)).with_reach(
        lambda h: 0.4 * np.asarray(h))
    sol = reach_ocp.solve_best_branch(prob)
    assert sol.success and sol.reach_shortfall_m > 10.0
    np.testing.assert_allclose(sol.trajectory.state(sol.trajectory.t_final)[0, :2], [0.0, 0.0], atol=1.0)


@pytest.mark.parametrize("method", ["kkt", "casadi"])
def test_prices_with_binding_reach_rows_match_resolves(reach_ocp, kept, method):
    """Eq. 12-17 with the reach rows in the KKT system (theta enters them): the
    value's gradient against central differences of re-solves, the second-order
    prices against re-solves."""
    pts = np.array([[30.0, 10.0], [-20.0, 40.0], [25.0, -25.0]])
    pp = price_points(reach_ocp, kept, pts, method=method)

    def value(theta):
        return reach_ocp.solve(dataclasses.replace(kept.problem, target=tuple(theta)), warm=kept).objective

    h = 1.0
    fd = np.array([(value(np.array(e) * h) - value(-np.array(e) * h)) / (2 * h) for e in ([1, 0], [0, 1])])
    g, _ = reach_ocp.value_derivatives(kept.w, kept.problem.parameters(kept.psi_target), kept.lam_g,
                                       pp.dw_dtheta, pp.dlam_g_dtheta)
    np.testing.assert_allclose(g, fd, rtol=2e-3, atol=1e-6)
    resolved = np.array([value(p) for p in pts])
    np.testing.assert_allclose(pp.second_order, resolved, rtol=3e-4)
    # the quadratic term is what brings them there: the first-order value misses by more
    first = kept.objective + (pts - np.asarray(kept.problem.target)) @ g
    assert np.max(np.abs(first / resolved - 1)) > 3 * np.max(np.abs(pp.second_order / resolved - 1))


def test_the_paper_prices_are_the_terminal_multipliers(plain_ocp):
    """Without reach rows the value's derivatives are eq. 11's: -lambda_xy and its change."""
    km = KinematicModel(v_h=15.0, v_d=10.0, psi_dot_max=0.2, w_x=3.0)
    sol = plain_ocp.solve_best_branch(LandingProblem(x0=(-300.0, 200.0, 800.0, 0.0), model=km, target=(0.0, 0.0)))
    pp = price_points(plain_ocp, sol, [[10.0, 0.0]])
    xy = plain_ocp.g_layout.slice("terminal_xy")
    g, H = plain_ocp.value_derivatives(sol.w, sol.problem.parameters(sol.psi_target), sol.lam_g,
                                       pp.dw_dtheta, pp.dlam_g_dtheta)
    np.testing.assert_allclose(g, -sol.lam_g[xy], rtol=1e-12, atol=1e-14)
    H_paper = -pp.dlam_g_dtheta[xy, :]
    np.testing.assert_allclose(H, 0.5 * (H_paper + H_paper.T), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("level", ["light", "moderate"])
@pytest.mark.parametrize("k", [0.5, 1.0])
def test_the_margin_is_the_integral_of_sigma_u(level, k):
    tree = Settings().replace(guidance={"reach_margin_sigma": k})
    h_f = REACH_FINAL_M
    heights = np.array([0.0, h_f - 1.0, h_f, 450.0, 900.0, 1500.0])
    got = reach_margin(heights, 9.5, level, tree)
    want = [k / 9.5 * quad(lambda z: float(intensities(z, level)[0]), h_f, h, limit=200)[0] if h > h_f else 0.0
            for h in heights]
    np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-9)


@pytest.mark.parametrize("level,k", [("none", 1.0), ("moderate", 0.0)])
def test_no_margin_without_turbulence_or_k(level, k):
    tree = Settings().replace(guidance={"reach_margin_sigma": k})
    np.testing.assert_array_equal(reach_margin([300.0, 1000.0], 10.0, level, tree), 0.0)


@pytest.mark.parametrize("margin,msg", [(lambda h: -np.ones_like(h), "finite and >= 0"),
                                        (lambda h: np.full_like(h, np.nan), "finite and >= 0")])
def test_with_reach_rejects_bad_margins(problem, margin, msg):
    with pytest.raises(ValueError, match=msg):
        problem.with_reach(margin)


def test_a_reach_of_the_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match=f"{WIND_KNOTS} margins"):
        LandingProblem(x0=START, model=MODEL, target=(0.0, 0.0), reach=(1.0, 2.0))
