"""Parameter set, dispersion and the kinematic model (eq. 10)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.models import AERO_COEFFICIENTS, PARAM_NAMES, KinematicModel, ParafoilParams


def test_nominal_values_of_the_shared_document(nominal):
    assert nominal.m == 1555 and (nominal.Jxx, nominal.Jyy, nominal.Jzz) == (5660, 2560, 4520)
    assert (nominal.b, nominal.c, nominal.S_p) == (14.3, 5.8, 100)
    assert (nominal.ma_x, nominal.ma_y, nominal.ma_z) == (9.39, 18.75, 336.64)
    assert (nominal.C_m0, nominal.C_malpha, nominal.C_ndeltaa) == (0.35, -0.72, 0.0115)


def test_vector_roundtrip(nominal):
    v = nominal.to_vector()
    assert v.size == len(PARAM_NAMES)
    assert ParafoilParams.from_vector(v) == nominal


def test_dispersion_statistics(nominal):
    """3 sigma = 5 %: relative deviations have mean 0 and std 0.05/3; geometry untouched."""
    rng = np.random.default_rng(7)
    n = 4000
    draws = np.array([[getattr(nominal.dispersed(rng, 0.05), c) / getattr(nominal, c) - 1 for c in AERO_COEFFICIENTS]
                      for _ in range(n)])
    sigma = 0.05 / 3
    # Standard error of the std estimate: sigma / sqrt(2 n); allow 4 of them.
    np.testing.assert_allclose(draws.std(axis=0), sigma, atol=4 * sigma / np.sqrt(2 * n))
    np.testing.assert_allclose(draws.mean(axis=0), 0.0, atol=4 * sigma / np.sqrt(n))
    d = nominal.dispersed(rng, 0.05)
    for name in set(PARAM_NAMES) - set(AERO_COEFFICIENTS):
        assert getattr(d, name) == getattr(nominal, name)


def test_dispersion_is_reproducible(nominal):
    a = nominal.dispersed(np.random.default_rng(3), 0.05)
    b = nominal.dispersed(np.random.default_rng(3), 0.05)
    c = nominal.dispersed(np.random.default_rng(4), 0.05)
    assert a == b and a != c


@pytest.mark.parametrize("bad", [-0.1, 1.0, np.nan])
def test_dispersion_rejects_bad_fraction(nominal, bad):
    with pytest.raises(ValueError, match="three_sigma_fraction"):
        nominal.dispersed(np.random.default_rng(0), bad)


def test_parameters_validate():
    with pytest.raises(ValueError, match="m must be positive"):
        ParafoilParams(m=-1.0)
    with pytest.raises(ValueError, match="finite"):
        ParafoilParams(C_D0=float("nan"))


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
