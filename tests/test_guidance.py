"""The guidance policy (paraswarm.coordination.guidance) against closed forms, without
solvers: the phases, the range reserve's taper, the planning model and wind, the NMPC's
reference time, and the model correction's window, offsets and fixed filter."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from paraswarm.control.correction import correct_model
from paraswarm.coordination.guidance import (GuidancePolicy, ModelCorrection, brake_offsets, correction_window,
                                             fixed_filter, glide_table, held_brakes, next_guidance_time,
                                             planning_model, planning_wind, reference_time, reserve_taper,
                                             terminal_phase)
from paraswarm.models.kinematic import KinematicModel
from paraswarm.models.trim import kinematic_speeds
from paraswarm.settings import PhaseSchedule, Settings

S = Settings()
KM0 = KinematicModel.from_trim(None, 3.0, 0.25, 0.8)
KNOWN = np.array([3.0, 0.0, 0.0])


@pytest.mark.parametrize("height, sink, lookahead, terminal", [
    (230.0, 4.0, True, True),     # 230 - 40 < 200: the next regular update would come below
    (230.0, 4.0, False, False),
    (240.0, 4.0, True, False),    # 240 - 40 = 200: not below
    (199.0, 0.0, False, True),
    (1000.0, 4.0, True, False),
])
def test_the_terminal_phase_looks_one_guidance_period_ahead(height, sink, lookahead, terminal):
    s = Settings().replace(guidance={"terminal_lookahead": lookahead})
    assert terminal_phase(height, sink, 10.0, s) is terminal
    assert GuidancePolicy(s, 10.0).terminal(height, sink) is terminal


def test_the_next_guidance_time_is_the_phase_period():
    g = S.guidance
    assert next_guidance_time(20.0, False, 10.0, g) == 30.0
    assert next_guidance_time(20.0, True, 10.0, g) == 20.0 + g.terminal_period_s == 22.0
    assert GuidancePolicy(S, 10.0).next_guidance_time(20.0, True) == 22.0


@pytest.mark.parametrize("height", [-10.0, 0.0, 199.0, 200.0, 250.0, 300.0, 399.0, 400.0, 1500.0])
def test_the_range_reserve_tapers_linearly_between_the_terminal_and_full_heights(height):
    ph = PhaseSchedule()  # terminal 200 m, full 400 m
    want = min(max((height - 200.0) / 200.0, 0.0), 1.0)
    assert reserve_taper(height, ph) == pytest.approx(want, abs=1e-15)
    assert reserve_taper(height, ph) == float(np.clip((height - ph.terminal_m) / (ph.reserve_full_m - ph.terminal_m),
                                                      0.0, 1.0))
    flat = PhaseSchedule(terminal_m=300.0, reserve_full_m=300.0)  # a step at 300 m
    assert reserve_taper(height, flat) == (1.0 if height > 300.0 else 0.0)


@pytest.mark.parametrize("alone", [False, True])
@pytest.mark.parametrize("height, terminal", [(1000.0, False), (300.0, False), (150.0, True)])
def test_the_planning_model_is_the_model_with_the_reserve_turn_factor_and_wind(alone, height, terminal):
    s = Settings().replace(guidance={"range_reserve": 0.05})
    model = dataclasses.replace(KM0, lambda_h=0.1, lambda_d=-0.05)
    got = planning_model(model, height, terminal, s, alone)
    reserve = (0.0 if alone else 0.05) * min(max((height - 200.0) / 200.0, 0.0), 1.0)
    assert got.v_h == model.v_h * (1.0 - reserve)
    assert got.psi_dot_max == (model.psi_dot_max * 1.25 if terminal else model.psi_dot_max)
    assert (got.v_d, got.lambda_h, got.lambda_d, got.w_x, got.w_y) == (model.v_d, 0.1, -0.05, model.w_x, model.w_y)
    windy = planning_model(model, height, terminal, s, alone, wind=np.array([4.0, -1.0]))
    assert (windy.w_x, windy.w_y) == (4.0, -1.0) and windy.v_h == got.v_h
    assert GuidancePolicy(s, 10.0, alone).planning_model(model, height, terminal) == got
    plain = Settings().replace(guidance={"terminal_turn_factor": 1.0})
    assert planning_model(model, 150.0, True, plain).psi_dot_max == model.psi_dot_max


@pytest.mark.parametrize("height", [0.0, 60.0, 150.0])
def test_the_planning_wind_is_the_gust_averaged_over_the_time_left(height):
    """``w + g tau / s (1 - exp(-s / tau))``, ``s = height / sink``: against quadrature."""
    g = np.array([1.2, -0.7, 0.4])
    tau = np.array([9.0, 7.0, 3.0])
    got = planning_wind(height, 5.0, KNOWN, KNOWN + g, tau, S)
    left = height / 5.0
    gg = ((KNOWN + g) - KNOWN)[:2]  # the estimate's deviation, as computed
    if left == 0.0:
        assert got.tolist() == (KNOWN[:2] + gg).tolist()
        return
    s = np.linspace(0.0, left, 20001)
    mean = np.trapezoid(g[:2, None] * np.exp(-s[None, :] / tau[:2, None]), s, axis=1) / left
    np.testing.assert_allclose(got, KNOWN[:2] + mean, rtol=1e-8)
    assert got.tolist() == (KNOWN[:2] + gg * tau[:2] / left * (1.0 - np.exp(-left / tau[:2]))).tolist()


@pytest.mark.parametrize("case", ["observer off", "no estimate yet", "above ceiling", "ceiling 0"])
def test_the_planning_wind_is_the_known_one_without_an_observed_one(case):
    settings = {"observer off": Settings().replace(nmpc={"wind_observer_s": 0.0}),
                "ceiling 0": Settings().replace(phases={"planning_wind_ceiling_m": 0.0})}.get(case, S)
    estimate = None if case == "no estimate yet" else KNOWN + np.array([1.0, -0.6, 0.0])
    height = 250.0 if case == "above ceiling" else 100.0
    assert planning_wind(height, 10.0, KNOWN, estimate, np.ones(3), settings) is None


class _Plan:
    """A stand-in solution: a straight descent ``h = 500 - 5 (t - t0)`` from ``t0``."""

    def __init__(self, t0=10.0):
        self.trajectory = self
        self.t0, self.duration, self.t_final = t0, 100.0, t0 + 100.0
        self.problem = self
        self.model = dataclasses.replace(KM0, v_d=4.0, lambda_d=1.0)
        self.terminal_miss = np.zeros(3)

    def state(self, ts):
        ts = np.atleast_1d(ts)
        return np.column_stack([ts, 0 * ts, 500.0 - 5.0 * (ts - self.t0), 0 * ts])


def test_the_reference_time_is_where_the_plan_has_the_predicted_altitude():
    plan = _Plan()
    g = S.guidance
    assert reference_time(plan, 21.0, 450.0, g) == 20.0  # 445 m at 21 s: 5 m higher is 1 s earlier
    assert reference_time(plan, 21.0, 440.0, g) == 22.0
    assert reference_time(plan, 11.0, 520.0, g) == 10.0  # not before the plan's start
    off = Settings().replace(guidance={"altitude_sync": False}).guidance
    assert reference_time(plan, 21.0, 450.0, off) == 21.0
    assert GuidancePolicy(S, 10.0).reference_time(plan, 21.0, 450.0) == 20.0


def test_the_fixed_filter_and_the_window():
    assert fixed_filter(0.2, 0.5, 0.1) == 0.2 + 0.1 * (0.5 - 0.2)
    assert fixed_filter(0.2, 0.5, 1.0) == 0.5  # gain 1: each window alone (the paper)
    c = S.correction  # start 15 s, horizon 10
    meas = [(float(k), np.full(4, k)) for k in range(40)]
    win = correction_window(meas, c)
    assert [t for t, _ in win] == [float(k) for k in range(29, 40)]
    assert correction_window(meas[:17], c) is None  # 15 and 16 only
    assert [t for t, _ in correction_window(meas[:18], c)] == [15.0, 16.0, 17.0]


def test_the_brake_offsets_are_the_glide_table_less_the_trim():
    b, vh, vd = glide_table()
    assert b[0] == 0.0 and b[-1] == 0.95 and len(b) == 12
    assert vh[3] == kinematic_speeds(None, float(b[3])).v_h
    assert held_brakes([1.0, 2.0000000001, 3.0], {1.0: 0.4, 2.0: 0.6}, 0.25) == [0.4, 0.6, 0.25]
    off = brake_offsets([0.4, 0.25], KM0)
    assert off.shape == (2, 2)
    assert off[0].tolist() == [np.interp(0.4, b, vh) - KM0.v_h, np.interp(0.4, b, vd) - KM0.v_d]


def _glide(n=31, t0=0.0, v=(16.0, 4.5), h0=1500.0):
    """Measurements of a straight glide along +x at ``v`` (ground), 1 s apart."""
    return [(t0 + k, np.array([v[0] * k, 0.0, h0 - v[1] * k, 0.0])) for k in range(n)]


def test_the_correction_is_eq_26_on_the_window_and_the_fixed_filter():
    s = Settings().replace(correction={"brake_aware": False})
    corr = ModelCorrection(s, KM0, 1.0, 0.25)
    meas = _glide()
    model = dataclasses.replace(KM0, lambda_h=0.05, lambda_d=-0.02)
    step = corr.correct(model, meas, 1365.0, {})
    window = np.array([m for _, m in meas[-11:]])
    ref = correct_model(KM0, window, 1.0, s.correction)
    assert step.t == 30.0
    assert step.lambda_h == 0.05 + 0.1 * (ref.lambda_h - 0.05)
    assert step.lambda_d == -0.02 + 0.1 * (ref.lambda_d - -0.02)
    assert step.model == dataclasses.replace(ref.model, lambda_h=step.lambda_h, lambda_d=step.lambda_d)
    assert step.solve_time_s >= 0.0
    # brake-aware: the offsets of the brakes held over the window's intervals
    aware = ModelCorrection(S, KM0, 1.0, 0.25).correct(model, meas, 1365.0, {20.0: 0.5, 21.0: 0.5})
    offsets = brake_offsets([0.5, 0.5] + [0.25] * 8, KM0)
    want = correct_model(KM0, window, 1.0, S.correction, speed_offsets=offsets)
    assert aware.lambda_h == 0.05 + 0.1 * (want.lambda_h - 0.05)


@pytest.mark.parametrize("case", ["disabled", "below the floor", "too few measurements"])
def test_the_correction_keeps_the_model(case):
    s = Settings().replace(correction={"enabled": False}) if case == "disabled" else S
    meas = _glide(n=21 if case == "too few measurements" else 31, t0=-4.0)  # from 15 s: 15, 16 only
    height = 399.0 if case == "below the floor" else 1000.0
    assert ModelCorrection(s, KM0, 1.0, 0.25).correct(KM0, meas, height, {}) is None
