"""The parameter set and its dispersion (paraswarm.models.params)."""

import numpy as np
import pytest

from paraswarm.models import AERO_COEFFICIENTS, PARAM_NAMES, ParafoilParams


def test_nominal_values_of_the_shared_document(nominal):
    assert nominal.m == 1555 and (nominal.Jxx, nominal.Jyy, nominal.Jzz) == (5660, 2560, 4520)
    assert (nominal.b, nominal.c, nominal.S_p) == (14.3, 5.8, 100)
    assert (nominal.ma_x, nominal.ma_y, nominal.ma_z) == (9.39, 18.75, 336.64)
    assert (nominal.C_m0, nominal.C_malpha, nominal.C_ndeltaa) == (0.35, -0.72, 0.0115)


def test_vector_roundtrip(nominal):
    v = nominal.to_vector()
    assert v.size == len(PARAM_NAMES)
    assert ParafoilParams.from_vector(v) == nominal


@pytest.mark.slow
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
