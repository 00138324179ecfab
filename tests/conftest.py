"""Shared fixtures."""

import numpy as np
import pytest

from paraswarm.models import ParafoilParams, glide


@pytest.fixture(scope="session")
def nominal():
    return ParafoilParams()


@pytest.fixture(scope="session")
def trim050():
    return glide(None, 0.5)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
