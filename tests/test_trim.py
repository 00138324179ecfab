"""Trim of the 6-DOF model against the shared document's figures and closed forms."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.models import KinematicModel, ParafoilParams, SixDOF, glide, kinematic_speeds, trim, turn_rate_curve
from paraswarm.scenario import load_scenario


def test_glide_at_076_matches_shared_figures():
    g = glide(None, 0.76)
    assert g.state[6] == pytest.approx(15.65, abs=0.01)
    assert g.state[7] == pytest.approx(0.0, abs=1e-9)
    assert g.state[8] == pytest.approx(8.27, abs=0.01)
    assert g.theta_deg == pytest.approx(-2.1, abs=0.05)
    assert g.horizontal_speed == pytest.approx(15.3, abs=0.05)
    assert g.sink_rate == pytest.approx(8.8, abs=0.05)
    assert g.glide_ratio == pytest.approx(1.74, abs=0.005)
    P = ParafoilParams()
    assert g.alpha_deg == pytest.approx(np.degrees(P.C_m0 / abs(P.C_malpha)), abs=1e-6)
    assert g.alpha_deg == pytest.approx(27.85, abs=0.01)


def test_brake_free_glide_matches_shared_figures():
    g = glide(None, 0.0)
    assert g.state[6] == pytest.approx(17.45, abs=0.01)
    assert g.state[8] == pytest.approx(9.22, abs=0.01)
    assert g.sink_rate == pytest.approx(11.1, abs=0.05)


@pytest.mark.parametrize("delta_s", [0.0, 0.3, 0.5, 0.76, 1.0])
def test_glide_closed_form(delta_s):
    """Straight glide from the force balance alone: alpha = C_m0/|C_malpha|,
    tan(gamma) = C_D,total / C_L, V from lift^2 + drag^2 = (m g)^2."""
    P = ParafoilParams()
    a = P.C_m0 / abs(P.C_malpha)
    CL = P.C_L0 + P.C_Lalpha * a + P.C_Ldeltas * delta_s
    CD = P.C_D0 + P.C_Dalpha2 * a**2 + P.C_Ddeltas * delta_s + P.S_s * P.C_Ds / P.S_p
    V = np.sqrt(2 * P.m * P.g / (P.rho * P.S_p * np.hypot(CL, CD)))
    gamma = np.arctan2(CD, CL)
    g = glide(P, delta_s)
    assert g.airspeed == pytest.approx(V, rel=1e-9)
    assert g.sink_rate == pytest.approx(V * np.sin(gamma), rel=1e-9)
    assert g.horizontal_speed == pytest.approx(V * np.cos(gamma), rel=1e-9)
    assert np.radians(g.theta_deg) == pytest.approx(a - gamma, abs=1e-9)


@pytest.mark.parametrize("delta_a, rate", [(0.3, 0.036), (0.5, 0.060), (1.0, 0.119)])
def test_turn_rates_match_shared_figures(delta_a, rate):
    t = trim(None, 0.0, delta_a)
    assert t.turn_rate == pytest.approx(rate, abs=0.0011)  # figures printed to 3 decimals
    t_left = trim(None, 0.0, -delta_a)
    assert t_left.turn_rate == pytest.approx(-t.turn_rate, rel=1e-6)  # symmetric vehicle


def test_turn_trim_is_an_equilibrium_of_the_full_model():
    """Simulating from the trimmed turn keeps body velocity and rates constant."""
    t = trim(None, 0.2, 0.5)
    m = SixDOF()
    u = (0.2, 0.7)  # delta_l, delta_r for delta_s = 0.2, delta_a = 0.5
    x0 = t.state + np.r_[0, 0, 1000, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    sol = solve_ivp(lambda _, x: m.rhs(x, u), (0, 60), x0, method="DOP853", rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(sol.y[6:12, -1], x0[6:12], atol=1e-6)
    assert sol.y[5, -1] == pytest.approx(t.turn_rate * 60, rel=1e-6)
    assert x0[2] - sol.y[2, -1] == pytest.approx(t.sink_rate * 60, rel=1e-8)


def test_turn_rate_monotone_in_asymmetric_brake():
    curve = turn_rate_curve(None, 0.5)
    rates = [p.turn_rate for p in curve]
    assert rates[0] == pytest.approx(0.0, abs=1e-10)
    assert np.all(np.diff(rates) > 0)
    assert curve[-1].delta_a == pytest.approx(0.5)


def test_kinematic_speeds_come_from_trim():
    k = kinematic_speeds(None, 0.5, turn_fraction=0.8)
    g = glide(None, 0.5)
    assert (k.v_h, k.v_d) == (g.horizontal_speed, g.sink_rate)
    # One operating point: the turn limit is that of the same brake with the largest
    # admissible asymmetric deflection (eq. 3), not the faster turns of lower brakes.
    assert k.max_turn_rate == pytest.approx(abs(trim(None, 0.5, 0.5).turn_rate))
    assert k.psi_dot_max == pytest.approx(0.8 * k.max_turn_rate)
    assert abs(trim(None, 0.5, 0.45).turn_rate) < k.max_turn_rate < abs(trim(None, 0.0, 1.0).turn_rate)
    km = KinematicModel.from_trim(None, wind_speed=3.0, delta_s=0.5, turn_fraction=0.8)
    assert (km.v_h, km.v_d, km.psi_dot_max, km.w_x) == (k.v_h, k.v_d, k.psi_dot_max, 3.0)


def test_trim_rejects_inadmissible_deflections():
    with pytest.raises(ValueError, match="eq. 3"):
        trim(None, 0.8, 0.5)


def test_table1_initial_states_lie_near_the_trim_glide():
    g = glide(None, 0.76)
    for i, x in enumerate(load_scenario("paper").initial_states()):
        V = np.linalg.norm(x[6:9])
        alpha = np.degrees(np.arctan2(x[8], x[6]))
        assert abs(V / g.airspeed - 1) < 0.05, f"parafoil {i + 1}: speed {V:.2f} vs trim {g.airspeed:.2f}"
        assert abs(alpha - g.alpha_deg) < 3.5, f"parafoil {i + 1}: alpha {alpha:.1f} vs trim {g.alpha_deg:.1f}"
        assert abs(np.degrees(x[3])) < 5 and abs(np.degrees(x[4]) - g.theta_deg) < 7
        assert np.all(np.abs(np.degrees(x[9:12])) < 1.5)
