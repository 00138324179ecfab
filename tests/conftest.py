"""Shared fixtures."""

import os
import shutil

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


@pytest.fixture(scope="session")
def ray():
    """One local Ray for the whole test run (2 CPUs, no dashboard); the tests that use it
    share one xdist worker (``@pytest.mark.xdist_group("ray")``)."""
    import ray as ray_

    ray_.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray_
    ray_.shutdown()


@pytest.fixture(scope="session")
def chromium():
    """Headless Chromium's executable; skips without it (fails when
    ``PARASWARM_REQUIRE_CHROMIUM`` is set, as in CI)."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    if os.environ.get("PARASWARM_REQUIRE_CHROMIUM"):
        pytest.fail("Chromium is required here (PARASWARM_REQUIRE_CHROMIUM) but not installed: apt-get install chromium")
    pytest.skip("Chromium not installed (Debian: apt-get install chromium; .ci/run installs it)")
