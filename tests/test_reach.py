"""Energy management: eq. 11's reach rows (beyond the paper) against independent truth:
the reach disc of eq. 10 computed from the plan's own nodes, re-solves of the landing
problem for its prices, quadrature of Dryden's sigma_u for the margin."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad

from paraswarm.coordination.guidance import reach_margin
from paraswarm.models import KinematicModel
from paraswarm.planning.landing import WIND_KNOTS, LandingOCP, LandingProblem, LandingSettings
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
        out.append(np.hypot(d, ocp.settings.reach_smoothing_m) - m.v_h * left + _margin_at(prob, h))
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
    h_f = tree.phases.reach_final_m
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


@pytest.mark.parametrize("weight", [10.0, 100.0])
def test_a_detour_spends_range_only_from_the_surplus(kept, weight):
    """A neighbour glides 200 m ahead of us on our line at our speed and sink. Eq. 25
    with eq. 11's reach weight (0.03 per metre) detours out of the reach disc (a node
    55 m beyond it) and misses the landing altitude by 17 m; with
    landing.avoidance_reach_weight at ``weight`` the detour keeps every node within the
    margin, keeps d_s and lands on the point."""
    from paraswarm.planning.replanning import AvoidanceSolver
    from paraswarm.planning.trajectory import straight_trajectory

    t = np.linspace(0.0, 100.0, 2001)
    out = {}
    for w in (0.0, weight):
        solver = AvoidanceSolver(LandingSettings(reach_weight=0.03, avoidance_reach_weight=w))
        assert solver.reach_weight == (0.03 if w == 0.0 else w)
        ocp = solver.ocp(1)
        ahead = straight_trajectory(0.0, (-400.0, 330.0, 1000.0), (15.0, 0.0, -10.0), 0.0, ocp.basis, elements=4)
        sol, _, _ = solver.solve(kept, [ahead], 50.0, 0.0)
        dist = np.linalg.norm(sol.trajectory.state(t)[:, :3] - ahead.state(t)[:, :3], axis=1)
        out[w] = sol, dist
    (old, d_old), (new, d_new) = out[0.0], out[weight]
    assert old.success and old.reach_shortfall_m > 30.0 and np.max(np.abs(old.terminal_miss[:3])) > 10.0
    assert new.success and new.reach_shortfall_m < 1e-3 and np.max(np.abs(new.terminal_miss[:3])) < 1e-3
    assert new.separation_shortfall_m < 1e-3 and d_new.min() > 50.0 and d_old.min() > 50.0


def test_without_reach_rows_eq25_has_none_whatever_its_weight():
    from paraswarm.planning.replanning import AvoidanceSolver

    solver = AvoidanceSolver(LandingSettings(avoidance_reach_weight=10.0))
    assert solver.reach_weight == 0.0 and not len(solver.ocp(1).reach_nodes)


def _dubins_to_point(D, psi, R):
    """The shortest path (m) from the origin heading ``psi`` to the point ``D`` of a
    vehicle turning on circles of radius at least ``R``, free final heading: a turn on
    the left or the right circle to the tangent towards ``D``, then straight (the
    shorter; a circle with ``D`` inside it is not used, inf if ``D`` is inside both)."""
    best = np.inf
    for side in (1.0, -1.0):
        c = side * R * np.array([-np.sin(psi), np.cos(psi)])
        dc = np.hypot(*(D - c))
        if dc < R:
            continue
        start = np.arctan2(-c[1], -c[0])
        tangent = np.arctan2(D[1] - c[1], D[0] - c[0]) - side * np.arccos(R / dc)
        arc = (side * (tangent - start)) % (2 * np.pi)
        best = min(best, R * arc + np.sqrt(dc ** 2 - R ** 2))
    return best


@pytest.fixture(scope="module")
def turn_ocp():
    return LandingOCP(LandingSettings(reach_weight=0.03, reach_turn=True))


def test_the_turn_adds_the_bearing_term_to_the_rows(turn_ocp, reach_ocp, kept):
    """With reach_turn the rows are the disc's plus R (A - sin A) at each node, A the
    angle from the node's heading to the drifted point's bearing (its cosine over the
    smoothed distance), R = v_h / psi_dot_max (recomputed from the plan's nodes)."""
    tr, prob = kept.trajectory, kept.problem
    times = tr.t0 + reach_ocp.node_times(tr.duration)
    extra = []
    for i in reach_ocp.reach_nodes:
        x = tr.state(times[i])[0]
        left = (x[2] - prob.z_f) / MODEL.v_d
        D = np.asarray(prob.target) - x[:2] - np.array([MODEL.w_x, MODEL.w_y]) * left
        eps = reach_ocp.settings.reach_smoothing_m
        A = np.arccos((D[0] * np.cos(x[3]) + D[1] * np.sin(x[3])) / np.hypot(np.hypot(*D), eps))
        extra.append(MODEL.v_h / MODEL.psi_dot_max * (A - np.sin(A)))
    np.testing.assert_allclose(turn_ocp.reach_rows(kept.w, prob, kept.psi_target),
                               _disc_rows(kept, reach_ocp) + np.array(extra), atol=1e-6)
    assert max(extra) > 1.0  # the plan turns at some node: the term acts


@pytest.mark.parametrize("distance_r", [1.0, 2.0, 5.0, 30.0])
def test_the_turn_term_is_a_lower_bound_of_the_shortest_turning_path(distance_r):
    """|D| + R (A - sin A) never exceeds the turn-then-straight path to the point
    (closed form; the shortest Dubins path to a point outside both turning circles),
    and approaches it as |D| / R grows (within 0.3 % at 30 R)."""
    R = 75.0
    gaps = []
    for bearing in np.linspace(-np.pi, np.pi, 97):
        D = distance_r * R * np.array([np.cos(bearing), np.sin(bearing)])
        exact = _dubins_to_point(D, 0.0, R)
        if not np.isfinite(exact):
            continue
        A = abs(bearing)
        bound = np.hypot(*D) + R * (A - np.sin(A))
        assert bound <= exact + 1e-9
        gaps.append((exact - bound) / exact)
    assert gaps
    if distance_r >= 30.0:
        assert max(gaps) < 3e-3


def test_a_plan_with_the_turn_keeps_its_margin_and_lands(turn_ocp, problem):
    sol = turn_ocp.solve_best_branch(problem)
    assert sol.success and sol.reach_shortfall_m < 1e-3
    np.testing.assert_allclose(sol.trajectory.state(sol.trajectory.t_final)[0, :2], [0.0, 0.0], atol=1.0)
