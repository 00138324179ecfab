"""Shared fixtures, and the helpers several test files use."""

import dataclasses
import os
import shutil

import numpy as np
import pytest

from paraswarm.coordination.agent import AgentSpec
from paraswarm.models import ParafoilParams, glide, trim
from paraswarm.scenario import load_scenario
from paraswarm.settings import Settings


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

    ray_.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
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


@pytest.fixture(scope="module")
def sc():
    """The paper's scenario (Table 1)."""
    return load_scenario("paper")


@pytest.fixture(scope="module")
def x_trim():
    """The trim state at 25 % brake, 1000 m up."""
    x = trim(None, 0.25, 0.0).state.copy()
    x[2] = 1000.0
    return x


def _spec(sc, agent: int = 0, **kw) -> AgentSpec:
    """Agent ``agent``'s spec for scenario ``sc`` (default settings, 1 s control and 10 s
    guidance periods), with ``kw`` replaced."""
    spec = AgentSpec(agent=agent, settings=Settings(), wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                     turn_fraction=sc.vehicle.turn_fraction, center=tuple(sc.landing.center),
                     z_f=sc.landing.altitude, psi_f=sc.landing.heading, control_period_s=1.0,
                     guidance_period_s=10.0)
    return dataclasses.replace(spec, **kw)


def _specs(sc, ids):
    return [_spec(sc, i) for i in ids]


def small_drop(tmp_path, n: int):
    """``campaigns/drops/dz-12.toml`` with its first ``n`` parafoils and ``n + 1`` landing
    points, written under ``tmp_path``; returns its path."""
    import tomllib
    from pathlib import Path

    import tomli_w

    dz = Path(__file__).resolve().parents[1] / "campaigns" / "drops" / "dz-12.toml"
    raw = tomllib.loads(dz.read_text(encoding="utf-8"))
    raw["parafoil"] = raw["parafoil"][:n]
    raw["landing"]["points"] = raw["landing"]["points"][:n + 1]
    path = tmp_path / "dz-small.toml"
    path.write_text(tomli_w.dumps(raw), encoding="utf-8")
    return path
