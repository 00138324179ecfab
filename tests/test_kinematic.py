"""The kinematic model (eq. 10; paraswarm.models.kinematic): closed form against
integration, the turn circle."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.models import KinematicModel


@pytest.mark.parametrize("u_psi", [0.0, 0.03, -0.05])
def test_kinematic_closed_form_against_integration(u_psi):
    km = KinematicModel(v_h=15.7, v_d=9.5, psi_dot_max=0.056, w_x=3.0, w_y=-0.5, lambda_h=0.4, lambda_d=-0.2)
    x0 = np.array([-300.0, -800.0, 1200.0, 0.3])
    sol = solve_ivp(lambda t, x: km.rhs(x, u_psi), (0, 80), x0, method="DOP853", rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(km.propagate(x0, u_psi, 80.0), sol.y[:, -1], rtol=1e-9, atol=1e-7)


def test_kinematic_turn_circle_radius():
    """In still air a constant turn closes a circle of radius v_h / u_psi."""
    km = KinematicModel(v_h=15.0, v_d=9.0, psi_dot_max=0.1)
    u = 0.05
    pts = np.array([km.propagate([0, 0, 1000, 0], u, t)[:2] for t in np.linspace(0, 2 * np.pi / u, 50)])
    centre = np.array([0.0, 15.0 / u])
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), 15.0 / u, rtol=1e-12)
    np.testing.assert_allclose(pts[-1], [0, 0], atol=1e-9)


def test_kinematic_rejects_nonphysical_speeds():
    with pytest.raises(ValueError, match="v_h"):
        KinematicModel(v_h=0.0, v_d=9.0, psi_dot_max=0.1)
