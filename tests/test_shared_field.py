"""The shared turbulence field against the standard's spectra and isotropic turbulence's
closed-form correlations (docs/model.md)."""

import numpy as np
import pytest
from scipy import integrate

from paraswarm.scenario import load_scenario
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind import WindField, intensities, scale_lengths, spectrum_u, spectrum_vw
from paraswarm.wind.shared import SharedTurbulence, energy_cdf


def _energy(x):
    """Dryden's isotropic energy spectrum at unit intensity, in x = k L."""
    return 8.0 / np.pi * x**4 / (1.0 + x**2) ** 3


@pytest.mark.parametrize("x", [0.1, 0.7, 1.0, 3.0, 40.0])
def test_energy_cdf_is_the_integral_of_the_spectrum(x):
    val, _ = integrate.quad(_energy, 0.0, x, limit=200)
    assert energy_cdf(x) == pytest.approx(val / 1.5, rel=1e-9)
    assert energy_cdf(1e9) == pytest.approx(1.0, abs=1e-8)


def _path_periodogram(h, seeds, n=2048, ds=4.0):
    """One-sided periodogram (per rad/m) of (u, v, w) along a straight path along +x at height h."""
    x = np.arange(n) * ds
    acc = 0.0
    for s in seeds:
        f = SharedTurbulence("light", 1, seed=s)
        g = f.at(np.column_stack([x, np.full(n, 40.0), np.full(n, -h)]), np.full(n, h))
        G = np.fft.rfft(g - g.mean(0), axis=0)
        acc = acc + np.abs(G) ** 2 * ds / (n * np.pi)
    return np.fft.rfftfreq(n, ds) * 2 * np.pi, acc / len(seeds)


@pytest.mark.parametrize("h", [1000.0, 120.0])
def test_spectra_along_a_path_are_the_standards(h):
    """Along the mean wind, u has Dryden's Phi_u and v, w Phi_v with their own sigma and L."""
    om, P = _path_periodogram(h, range(16))
    su, sv, sw = intensities(h, "light")
    lu, lv, lw = scale_lengths(h, "light")
    model = np.column_stack([spectrum_u(om, su, lu), spectrum_vw(om, sv, lv), spectrum_vw(om, sw, lw)])
    for lo, hi in [(0.005, 0.02), (0.02, 0.08), (0.08, 0.25)]:
        m = (om >= lo) & (om < hi)
        ratio = P[m].mean(0) / model[m].mean(0)
        np.testing.assert_allclose(ratio, 1.0, atol=0.2, err_msg=f"band {lo}-{hi} rad/m at {h} m")


def test_spatial_correlation_is_isotropic_drydens():
    """Longitudinal exp(-r/L), transverse (1 - r/2L) exp(-r/L) at 1000 m (isotropic there)."""
    h = 1000.0
    L = scale_lengths(h, "light")[0]
    s2 = intensities(h, "light")[0] ** 2
    rng = np.random.default_rng(0)
    rs = np.array([20.0, 200.0, 2000.0])
    cu = np.zeros(3)
    cv = np.zeros(3)
    n_seeds, n_pts = 30, 200
    for s in range(n_seeds):
        f = SharedTurbulence("light", 1, seed=100 + s)
        p = np.column_stack([rng.uniform(-2e4, 2e4, (n_pts, 2)), np.full(n_pts, -h)])
        a = f.at(p, np.full(n_pts, h))
        for i, r in enumerate(rs):
            b = f.at(p + [r, 0.0, 0.0], np.full(n_pts, h))
            cu[i] += np.mean(a[:, 0] * b[:, 0])
            cv[i] += np.mean(a[:, 1] * b[:, 1])
    cu /= n_seeds * s2
    cv /= n_seeds * s2
    np.testing.assert_allclose(cu, np.exp(-rs / L), atol=0.08)
    np.testing.assert_allclose(cv, (1 - rs / (2 * L)) * np.exp(-rs / L), atol=0.08)
    assert cu[0] > 0.85 and cv[0] > 0.85 and abs(cu[2]) < 0.1 and abs(cv[2]) < 0.1


def test_the_field_is_frozen_and_carried_by_the_mean_wind():
    """A point drifting with the mean wind meets the same gust at every step; a fixed one does not."""
    speed = 4.0
    drift = WindField(speed, "light", 2, seed=3, field="shared")
    g0 = None
    fixed = []
    for k in range(50):
        w = drift.step(np.array([600.0, 600.0]), 15.0, 0.1, position=np.array([[speed * 0.1 * k, 0.0], [0.0, 0.0]]))
        g0 = w[0] if g0 is None else g0
        np.testing.assert_allclose(w[0], g0, atol=1e-12)
        fixed.append(w[1])
    assert np.ptp(np.array(fixed), axis=0).max() > 0.05


def test_a_vehicle_meets_the_same_air_whoever_else_flies():
    pos = np.array([[10.0, -30.0], [500.0, 70.0], [-800.0, 1.0]])
    h = np.array([900.0, 400.0, 50.0])
    swarm = WindField(3.0, "moderate", 3, seed=5, field="shared").step(h, 15.0, 0.1, position=pos)
    for i in range(3):
        alone = WindField(3.0, "moderate", 1, seed=5, field="shared").step(h[i:i + 1], 15.0, 0.1,
                                                                          position=pos[i:i + 1])
        np.testing.assert_array_equal(alone[0], swarm[i])
    other = WindField(3.0, "moderate", 3, seed=6, field="shared").step(h, 15.0, 0.1, position=pos)
    assert not np.allclose(other, swarm)


def test_the_shared_field_needs_positions_and_a_known_name():
    with pytest.raises(ValueError, match="ground positions"):
        WindField(3.0, "light", 2, field="shared").step(np.array([500.0, 500.0]), 15.0, 0.1)
    with pytest.raises(ValueError, match="per-vehicle, shared"):
        WindField(3.0, "light", 2, field="common")


@pytest.mark.parametrize("field, close", [("shared", True), ("per-vehicle", False)])
def test_two_vehicles_20_m_apart_fly_through_the_same_gusts_only_in_the_shared_field(field, close):
    """In the simulator: two parafoils side by side 20 m apart, 60 s open loop at zero deflection."""
    sc = load_scenario("paper")
    p = sc.vehicle_params()[0]
    x0 = np.repeat(sc.initial_states()[:1], 2, axis=0)
    x0[1, 1] += 20.0
    sim = TruthSimulator([p, p], x0, WindField(3.0, "moderate", 2, seed=4, field=field), SimConfig())
    sim.advance(60.0)
    _, _, _, wind = sim.log.arrays()
    gust = wind - [3.0, 0.0, 0.0]
    # Relative difference sqrt(2 (1 - rho)): 0 for the same gusts, sqrt(2) for independent ones.
    diff = np.sqrt(np.mean((gust[:, 0] - gust[:, 1]) ** 2, axis=0) / np.mean(gust**2, axis=(0, 1)))
    if close:
        assert diff.max() < 0.5
    else:
        assert diff.min() > 0.8
