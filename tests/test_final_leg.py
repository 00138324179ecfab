"""The final leg (landing.final_leg_m): the plan's last metres of descent flown straight
on the terminal heading, checked against the closed-form straight glide of eq. 10 and
against re-solves for the pricing."""

import math

import numpy as np
import pytest

from paraswarm.models import KinematicModel
from paraswarm.planning.landing import LandingOCP, LandingProblem, LandingSettings
from paraswarm.planning.plan import price_row

MODEL = KinematicModel(v_h=14.0, v_d=5.0, psi_dot_max=0.2, w_x=3.0, w_y=-1.0)


def _problem(height=800.0, target=(0.0, 0.0)):
    return LandingProblem(x0=(-300.0, -500.0, height, 0.5), model=MODEL, target=target, z_f=0.0, psi_f=math.pi)


@pytest.mark.parametrize("leg, expected", [(60.0, [27, 28, 29]), (100.0, [26, 27, 28, 29]),
                                           (200.0, list(range(22, 30)))])
def test_the_plan_ends_with_a_straight_glide_on_the_terminal_heading(leg, expected):
    """From 800 m over 30 elements (26.7 m of descent each), the elements that end
    less than the leg's height above z_f have zero heading rate, and on them the plan
    is eq. 10's straight glide at psi_f: positions linear in time at the ground velocity
    v_h e(psi_f) + w, reaching the point. Without the leg the same plan still turns
    there."""
    problem = _problem()
    ocp = LandingOCP(LandingSettings(final_leg_m=leg))
    K = ocp.settings.elements
    np.testing.assert_array_equal(ocp.final_leg(problem), expected)
    sol = ocp.solve_best_branch(problem)
    assert sol.success and np.max(np.abs(sol.terminal_miss[:3])) < 1e-4
    U = ocp.w_layout.unpack(sol.w)["U"]
    np.testing.assert_array_equal(U[expected], 0.0)
    tr = sol.trajectory
    t_leg = tr.t0 + tr.duration * expected[0] / K
    assert tr.state(t_leg)[0, 2] >= leg  # at least the leg's height of straight descent
    t = np.linspace(t_leg, tr.t_final, 41)
    s = tr.state(t)
    psi = sol.psi_target
    np.testing.assert_allclose(s[:, 3], psi, atol=1e-9)
    ground = np.array([MODEL.v_h * math.cos(psi) + MODEL.w_x, MODEL.v_h * math.sin(psi) + MODEL.w_y])
    end = np.asarray(problem.target)
    np.testing.assert_allclose(s[:, :2], end + np.outer(t - tr.t_final, ground), atol=1e-3)
    free = LandingOCP().solve_best_branch(problem)
    u_free = LandingOCP().w_layout.unpack(free.w)["U"]
    assert np.max(np.abs(u_free[expected])) > 1e-3  # the leg is a constraint that acts


@pytest.mark.parametrize("height, expected", [(130.0, []), (150.0, list(range(10, 30))), (800.0, [26, 27, 28, 29])])
def test_the_leg_is_fixed_in_height_and_laid_where_a_turn_onto_it_fits(height, expected):
    """A 100 m leg for a vehicle sinking 5 m/s and turning 0.2 rad/s (a quarter turn
    descends 39.3 m): laid in every plan from above 139.3 m, on the elements that end
    below 100 m; the plans from lower steer freely (the plain plan, exactly)."""
    ocp = LandingOCP(LandingSettings(final_leg_m=100.0))
    problem = _problem(height)
    np.testing.assert_array_equal(ocp.final_leg(problem), expected)
    sol = ocp.solve_best_branch(problem)
    plain = LandingOCP().solve_best_branch(problem)
    if expected:
        np.testing.assert_array_equal(ocp.w_layout.unpack(sol.w)["U"][expected], 0.0)
        assert np.max(np.abs(plain.w - sol.w)) > 1e-3
    else:
        np.testing.assert_allclose(sol.w, plain.w, atol=1e-9)


def test_a_leg_shorter_than_an_element_still_has_one():
    """From 3000 m an element is 100 m of descent: a 40 m leg straightens the last one."""
    ocp = LandingOCP(LandingSettings(final_leg_m=40.0))
    np.testing.assert_array_equal(ocp.final_leg(_problem(3000.0)), [29])


def test_prices_with_the_leg_match_resolves():
    """Eq. 17's second-order prices of nearby points with the leg's bounds held: the
    re-solves' optimal values to 1e-4 relative."""
    ocp = LandingOCP(LandingSettings(final_leg_m=100.0))
    problem = _problem()
    ref = ocp.solve_best_branch(problem)
    pts = np.array([[20.0, 10.0], [-30.0, 40.0], [0.0, -50.0]])
    _, second, _ = price_row(ocp, ref, pts)
    resolved = [ocp.solve(_problem(target=tuple(p)), warm=ref, psi_target=ref.psi_target).objective for p in pts]
    np.testing.assert_allclose(second, resolved, rtol=1e-4)


@pytest.mark.parametrize("value", [-1.0, math.nan])
def test_a_negative_leg_is_refused(value):
    with pytest.raises(ValueError, match="final_leg_m"):
        LandingSettings(final_leg_m=value)
