"""The moving obstacles of eq. 24-25 (planning/obstacles.py) against closed forms."""

import casadi as ca
import numpy as np
import pytest

from paraswarm.planning.collocation import radau_basis
from paraswarm.planning.landing import LandingOCP, LandingSettings
from paraswarm.planning.obstacles import (
    HALFSPACE_SCALE_M,
    LANDED_DROP,
    UNUSED_SLOT_ALTITUDE_M,
    CheckPoints,
    MovingObstacles,
    TrustRegion,
    obstacle_positions,
    required_distance,
)
from paraswarm.planning.trajectory import KinematicTrajectory


def _line(p0, v, T, elements=6, degree=3, t0=0.0):
    """A straight constant-velocity trajectory (the collocation polynomial is exact)."""
    basis = radau_basis(degree)
    s = np.concatenate([[0.0], ((np.arange(elements)[:, None] + basis.tau[1:][None, :]) / elements).ravel()])
    t = s * T
    nodes = np.c_[p0[0] + v[0] * t, p0[1] + v[1] * t, p0[2] + v[2] * t, np.zeros_like(t)]
    return KinematicTrajectory(t0=t0, duration=T, nodes=nodes, controls=np.zeros(elements), basis=basis)


def test_check_points_are_the_collocation_polynomial_at_the_check_times():
    basis = radau_basis(3)
    checks = CheckPoints(basis, 6, 3)
    tr = _line((1.0, 2.0, 300.0), (4.0, -3.0, -8.0), 30.0)
    t = checks.times(30.0)
    assert t.size == checks.size == 18 and t[-1] == pytest.approx(30.0) and np.all(np.diff(t) > 0) and t[0] > 0
    np.testing.assert_allclose(np.diff(t), 30.0 / 18)
    pos = np.asarray(checks.positions(ca.DM(tr.nodes.T)))  # (3, n) from the node states (4, nodes)
    np.testing.assert_allclose(pos.T, tr.state(t)[:, :3], atol=1e-9)


def test_trust_region_recentres_while_it_binds():
    region = TrustRegion(1.0, rounds=4)
    assert region.bounds(10.0, 0.0, 100.0) == (9.0, 11.0)
    assert region.bounds(0.5, 0.0, 100.0) == (0.0, 1.5)  # the problem's own bound
    assert region.binds(11.0, 9.0, 11.0, 0.0, 100.0) and region.binds(9.0, 9.0, 11.0, 0.0, 100.0)
    assert not region.binds(10.0, 9.0, 11.0, 0.0, 100.0)
    assert not region.binds(0.0, 0.0, 1.5, 0.0, 100.0)  # the problem's bound is not the region's
    calls = []

    def drifting(T_c, lo, hi):  # the solution wants T = 12.5: ends on the upper edge until reached
        calls.append((T_c, lo, hi))
        return min(hi, 12.5), True

    region.recentre(drifting, 10.0, 0.0, 100.0)
    assert calls == [(10.0, 9.0, 11.0), (11.0, 10.0, 12.0), (12.0, 11.0, 13.0)]
    calls.clear()
    region.recentre(lambda T_c, lo, hi: calls.append(T_c) or (hi, True), 10.0, 0.0, 100.0)
    assert calls == [10.0, 11.0, 12.0, 13.0]  # bounded by the rounds
    calls.clear()
    region.recentre(lambda T_c, lo, hi: calls.append(T_c) or (hi, False), 10.0, 0.0, 100.0)
    assert calls == [10.0]  # a failed solve is not re-centred
    calls.clear()
    region.recentre(lambda T_c, lo, hi: calls.append(T_c) or (lo, True), 200.0, 0.0, 100.0)
    assert calls[0] == 100.0  # the centre is clipped to the problem's bounds


def test_required_distance_covers_the_check_spacing_and_caps_recovery():
    t = np.array([1.0, 2.0, 3.0, 4.0])
    v_rel = np.tile([6.0, 8.0, 0.0], (4, 1))  # 10 m/s, check points 1 s apart: 5 m between them
    far = np.tile([500.0, 0.0, 0.0], (4, 1))
    need = required_distance(far, v_rel, t, 50.0, margin_m=1.0, recovery_mps2=0.5)
    np.testing.assert_allclose(need, np.hypot(50.0, 5.0) + 1.0)
    close = np.tile([10.0, 0.0, 0.0], (4, 1))  # 10 m apart now: opened at most a t^2 / 2
    need = required_distance(close, v_rel, t, 50.0, margin_m=1.0, recovery_mps2=0.5)
    np.testing.assert_allclose(need, 10.0 + 0.25 * t ** 2)


def test_obstacle_positions_drop_a_landed_parafoil():
    tr = _line((0.0, 0.0, 100.0), (10.0, 0.0, -10.0), 10.0)
    t = np.array([[-1.0, 5.0], [10.0, 12.0]])
    r = obstacle_positions(tr, t, 50.0)
    assert r.shape == (2, 2, 3)
    np.testing.assert_allclose(r[0, 0], [0.0, 0.0, 100.0])  # held at its first state before its start
    np.testing.assert_allclose(r[0, 1], [50.0, 0.0, 50.0], atol=1e-9)
    np.testing.assert_allclose(r[1, 0], [100.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(r[1, 1], [100.0, 0.0, -LANDED_DROP * 50.0], atol=1e-9)


@pytest.fixture(scope="module")
def ocp2():
    return LandingOCP(LandingSettings(elements=6), n_obstacles=2)


def test_parameter_values_are_named_and_unused_slots_are_far(ocp2):
    obs = ocp2.obstacles
    tr = _line((0.0, 0.0, 500.0), (10.0, 0.0, -10.0), 40.0)
    n, M = ocp2.checks.size, obs.settings.avoidance_window_samples
    p = obs.parameter_values([tr], 0.0, 50.0, 30.0, 1.0)
    assert p.size == obs.parameters.size == 2 + 2 * (3 * n * M + 4 * n)
    parts = obs.parameters.unpack(p)
    assert (parts["T_c"], parts["W"]) == (30.0, 1.0)
    tau = ocp2.checks.times(1.0)
    for m, T in enumerate(30.0 + np.linspace(-1.0, 1.0, M)):
        np.testing.assert_allclose(parts["samples[0]"][m], tr.state(tau * T)[:, :3], atol=1e-9)
    assert np.all(parts["samples[1]"][..., 2] == UNUSED_SLOT_ALTITUDE_M)
    for o in (0, 1):  # without a current trajectory: vertical placeholders and d_s plus the margin
        np.testing.assert_array_equal(parts[f"normals[{o}]"], np.tile([0.0, 0.0, 1.0], (n, 1)))
        np.testing.assert_array_equal(parts[f"demand[{o}]"], 50.0 + obs.settings.avoidance_margin_m)
    with pytest.raises(ValueError, match="3 frozen trajectories"):
        obs.parameter_values([tr] * 3, 0.0, 50.0, 30.0, 1.0)


def test_rows_interpolate_the_frozen_trajectory_in_the_final_time(ocp2):
    """Ball rows at T inside the window: the frozen position at tau_j T to within the
    interpolation error (exact at the samples)."""
    obs = ocp2.obstacles
    assert obs.slack_blocks == [("elastic", (obs.n_rows,)), ("buffer", (obs.n_rows,))]
    ball = MovingObstacles(LandingSettings(elements=6, avoidance_form="ball"), 1, ocp2.checks)
    assert ball.slack_blocks == [] and ball.slack_bounds(5.0) == {}
    tr = _line((0.0, 0.0, 700.0), (10.0, 0.0, -10.0), 60.0)  # airborne across the window
    own = _line((0.0, 30.0, 700.0), (10.0, 0.0, -10.0), 40.0)  # 30 m beside it
    p = ball.parameter_values([tr], 0.0, 50.0, 40.0, 1.0)
    X, T, P = ca.MX.sym("X", 4, ocp2.n_nodes), ca.MX.sym("T"), ca.MX.sym("p", p.size)
    f = ca.Function("rows", [X, T, P], [ball.rows(X, T, P)])
    for T_eval in (39.0, 39.5, 40.0, 40.7):
        rows = np.asarray(f(own.nodes.T, T_eval, p)).ravel()
        tau = ocp2.checks.times(1.0) * T_eval
        d_true = np.linalg.norm(own.state(tau * 40.0 / T_eval)[:, :3] - tr.state(tau)[:, :3], axis=1)
        d = 51.0 * np.sqrt(1.0 + rows)  # the ball rows: ||r - r_s||^2 / d^2 - 1
        np.testing.assert_allclose(d, d_true, rtol=1e-6)


def test_slack_start_is_feasible_and_the_buffer_capped():
    checks = CheckPoints(radau_basis(3), 3, 2)
    obs = MovingObstacles(LandingSettings(elements=3), 2, checks)
    rows = np.array([0.5, -0.1, -0.4, 0.0, 0.2, -0.05, 0.1, 0.1, -0.3, 0.0, 0.0, -0.01])
    assert rows.size == obs.n_rows
    start = obs.slack_start(rows, soft_m=10.0)
    b, e = start["buffer"], start["elastic"]
    assert b.size == e.size == obs.n_rows
    assert np.all(b >= 0) and np.all(b <= 10.0 / HALFSPACE_SCALE_M) and np.all(e >= 0)
    assert np.all(rows + e + b >= -1e-15)  # g + elastic + buffer >= 0 at the start
    lo, hi = obs.slack_bounds(10.0)["buffer"]
    assert lo == 0.0 and hi == 10.0 / HALFSPACE_SCALE_M
    assert obs.shortfall_m(rows, np.zeros(obs.parameters.size)) == pytest.approx(0.4 * HALFSPACE_SCALE_M)


def test_moving_obstacles_need_a_slot():
    with pytest.raises(ValueError, match="n_obstacles"):
        MovingObstacles(LandingSettings(), 0, CheckPoints(radau_basis(3), 30, 2))
    with pytest.raises(ValueError, match="no obstacles"):
        LandingOCP(LandingSettings(elements=4)).shortfall_m(np.zeros(1), np.zeros(1))
