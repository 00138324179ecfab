"""The NMPC's wind observer (paraswarm.control.observer): its filter and forecast against
the formulas, with a stand-in for the explained wind; and in the closed loop."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from paraswarm.control.observer import WindObserver, filter_gain, gust_times
from paraswarm.loop.single import fly_single
from paraswarm.scenario import load_scenario
from paraswarm.settings import NMPCSettings, PhaseSchedule, Settings
from paraswarm.wind.dryden import scale_lengths

KNOWN = np.array([3.0, 0.0, 0.0])
V = 17.5  # airspeed, m/s


class _Explained:
    """A stand-in for ``NMPCTracker.explained_wind``: returns ``winds`` in turn and
    records its arguments."""

    def __init__(self, *winds):
        self.winds = [np.asarray(w, dtype=float) for w in winds]
        self.calls = []

    def __call__(self, x_prev, u_prev, x_now, start, axes):
        self.calls.append((x_prev.copy(), u_prev.copy(), np.array(x_now), start.copy(), axes))
        return self.winds[len(self.calls) - 1]


def _observer(**kw):
    return WindObserver(NMPCSettings(**kw), KNOWN, 1.0, V, "light", 200.0)


def test_gust_times_and_gain_are_the_closed_forms():
    for h in (-5.0, 0.0, 30.0, 150.0, 700.0):
        np.testing.assert_array_equal(gust_times(h, "light", V), np.array(scale_lengths(max(h, 0.0), "light")) / V)
    assert filter_gain(1.0, 3.0) == 1.0 - math.exp(-1.0 / 3.0)
    assert _observer().gust_times(80.0).tolist() == gust_times(80.0, "light", V).tolist()


def test_the_update_is_the_first_order_filter_to_the_bit():
    """``est + (1 - exp(-T / tau)) (w - est)`` with the explained wind of the interval
    since the last control, one period before; the command and state of that control are
    what the explained wind is asked about."""
    obs = _observer()
    assert obs.enabled and obs.updates == 0 and obs.last is None
    np.testing.assert_array_equal(obs.estimate, KNOWN)
    w1, w2 = np.array([4.5, -1.0, 0.3]), np.array([2.0, 0.5, -0.2])
    explain = _Explained(w1, w2)
    x0, x1, x2 = np.arange(12.0), np.arange(12.0) + 1.0, np.arange(12.0) + 2.0
    u0, u1 = np.array([0.3, 0.1]), np.array([0.4, -0.1])
    assert obs.update(10.0, x0, u0, explain) is None  # nothing one period before
    assert obs.last[0] == 10.0 and obs.last[2].tolist() == u0.tolist()
    est = obs.update(11.0, x1, u1, explain)
    a = 1.0 - math.exp(-1.0 / 3.0)
    want = KNOWN + (1.0 - math.exp(-1.0 / 3.0)) * (w1 - KNOWN)
    assert est.tolist() == want.tolist() and obs.estimate.tolist() == want.tolist() and obs.updates == 1
    xp, up, xn, start, axes = explain.calls[0]
    assert xp.tolist() == x0.tolist() and up.tolist() == u0.tolist() and xn.tolist() == x1.tolist()
    assert start.tolist() == KNOWN.tolist() and axes == 2
    est2 = obs.update(12.0, x2, u1, explain)
    assert est2.tolist() == (want + a * (w2 - want)).tolist()
    assert explain.calls[1][3].tolist() == want.tolist()  # each step starts from the last estimate
    # a gap (a missed period) skips the update but remembers the control
    assert obs.update(13.5, x0, u0, explain) is None and obs.last[0] == 13.5 and obs.updates == 2


def test_the_observer_off_does_nothing():
    obs = _observer(wind_observer_s=0.0)
    explain = _Explained()
    assert not obs.enabled
    assert obs.update(1.0, np.zeros(12), np.zeros(2), explain) is None
    assert obs.update(2.0, np.zeros(12), np.zeros(2), explain) is None
    assert obs.last is None and explain.calls == [] and obs.forecast(50.0) is None


@pytest.mark.parametrize("height", [30.0, 150.0, 199.9, 200.0, 250.0])
def test_the_forecast_decays_the_gust_from_the_last_interval(height):
    obs = _observer()
    g = np.array([1.0, -0.6, 0.2])
    obs.estimate = KNOWN + g
    fc = obs.forecast(height)
    if height >= 200.0:
        assert fc is None
        return
    tau = np.array(scale_lengths(height, "light")) / V
    gg = obs.estimate - KNOWN
    assert fc.wind.tolist() == (KNOWN + gg * np.exp(-1.0 / tau)).tolist()
    assert fc.gust.tolist() == (gg * np.exp(-1.5 / tau)).tolist()
    assert fc.tau_s.tolist() == tau.tolist()


def test_the_observer_state_is_plain_data():
    obs = _observer()
    explain = _Explained([4.0, 0.0, 0.0])
    obs.update(0.0, np.ones(12), np.array([0.2, 0.0]), explain)
    obs.update(1.0, np.ones(12), np.array([0.2, 0.0]), explain)
    back = pickle.loads(pickle.dumps(obs))
    assert back.estimate.tolist() == obs.estimate.tolist() and back.updates == 1 and back.last[0] == 1.0


@pytest.mark.slow
def test_wind_observer_tracks_the_flown_wind_and_acts_only_below_its_ceiling():
    """The NMPC's wind observer (``NMPCSettings.wind_observer_s``) against the truth
    simulator's own wind (turbulence and the constant wind, averaged over each
    estimate's interval): its horizontal estimates follow the gusts; and the flight is
    the one without the observer, to the bit, until the vehicle is below the
    observer's ceiling (the estimate is made all along, used only there)."""
    sc = load_scenario("paper")
    on = fly_single(sc, 3, 2)  # the default: observer on
    off = fly_single(sc, 3, 2, Settings().replace(nmpc={"wind_observer_s": 0.0}))
    assert not off.wind_estimates
    t, x, _, w = on.sim.log.arrays()
    est = np.array(on.wind_estimates)
    truth = np.array([w[(t > te - 1.0 - 1e-9) & (t <= te + 1e-9), 0].mean(axis=0) for te in est[:, 0]])
    settled = est[:, 0] > 20.0
    err = est[settled, 1:3] - truth[settled, :2]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert np.all(rms < 0.6 * truth[settled, :2].std(axis=0)), rms  # the known wind: >= 1 x the std
    t2, x2 = off.sim.log.arrays()[:2]
    ceiling = PhaseSchedule().observer_ceiling_m
    high = x[:, 0, 2] > ceiling + 30.0  # a period's sink above it: the commands are still the same
    k = int(np.argmin(high))
    np.testing.assert_array_equal(x[:k, 0], x2[:k, 0])
    assert np.all(high[:k]) and k > 100
    assert np.abs(on.touchdown - off.touchdown).max() > 1e-3
