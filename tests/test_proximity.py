"""The coordinator's proximity policy (paraswarm.coordination.proximity) against closed
forms on straight-line geometry."""

import numpy as np
import pytest

from paraswarm.coordination.proximity import ProximityPolicy, closing_pairs, planned_min_distance, strayed_pairs
from paraswarm.settings import RunSettings


class _Line:
    """A stand-in plan: straight flight ``p0 + v (t - t0)`` (only ``state`` is used)."""

    def __init__(self, p0, v, t0=0.0):
        self.p0, self.v, self.t0 = np.asarray(p0, float), np.asarray(v, float), t0

    def state(self, ts):
        ts = np.atleast_1d(ts)
        xyz = self.p0[None, :] + (ts[:, None] - self.t0) * self.v[None, :]
        return np.hstack([xyz, np.zeros((len(ts), 1))])


def test_closing_pairs_and_planned_distance_against_closed_forms():
    """Head-on at 10 m/s each, 200 m apart with a 30 m lateral offset: closest at t = 10 s,
    30 m; the same geometry on straight plans gives the same least distance."""
    pos = np.array([[0.0, 0.0, 500.0], [200.0, 30.0, 500.0], [0.0, 1000.0, 500.0]])
    vel = np.array([[10.0, 0.0, -5.0], [-10.0, 0.0, -5.0], [0.0, 10.0, -5.0]])
    pairs = closing_pairs(pos, vel, np.arange(3), [4, 7, 9], horizon=12.0, d=50.0)
    assert [(a, b) for a, b, _ in pairs] == [(4, 7)]
    assert pairs[0][2] == pytest.approx(30.0, abs=1e-9)
    assert closing_pairs(pos, vel, np.arange(3), [4, 7, 9], horizon=8.0, d=60.0)[0][2] == pytest.approx(50.0)  # cut at 8 s
    plans = {4: _Line(pos[0], vel[0]), 7: _Line(pos[1], vel[1])}
    assert planned_min_distance(plans, 4, 7, 0.0, 12.0, samples=25) == pytest.approx(30.0, abs=1e-9)
    assert planned_min_distance(plans, 4, 9, 0.0, 12.0) == np.inf  # no plan known


@pytest.mark.parametrize("planned, measured, kept", [
    (68.0, 62.0, False),   # inside the buffer as planned: left to its plans
    (80.0, 62.0, True),    # 18 m closer than planned: strayed
    (45.0, 62.0, True),    # the plans themselves cut d_s + floor (an eq. 25 shortfall)
    (68.0, 53.0, True),    # within d_s + floor whatever the plans say
    (np.nan, 62.0, True),  # no usable plan: the distance alone decides
])
def test_plan_rule_keeps_the_pairs_thatstrayed_pairs(planned, measured, kept):
    """The "plan" proximity rule with d_s 50 m, margin 10 m, floor 5 m, on two parallel
    straight plans ``planned`` apart."""
    plans = {0: _Line([0.0, 0.0, 500.0], [10.0, 0.0, -5.0]), 1: _Line([0.0, planned, 500.0], [10.0, 0.0, -5.0])}
    got = strayed_pairs([(0, 1, measured)], plans, 0.0, 10.0, d_s=50.0, margin=10.0, floor=5.0)
    assert (got == [(0, 1, measured)]) is kept


def _head_on():
    """Agents 0 and 1 head-on, 30 m lateral offset, closest at t + 10 s; agent 2 far off."""
    pos = np.array([[0.0, 0.0, 500.0], [200.0, 30.0, 500.0], [0.0, 1000.0, 500.0]])
    vel = np.array([[10.0, 0.0, -5.0], [-10.0, 0.0, -5.0], [0.0, 10.0, -5.0]])
    return pos, vel


@pytest.mark.parametrize("rule", ["distance", "plan"])
def test_policy_replans_a_closing_pair_once_per_cooldown(rule):
    pos, vel = _head_on()
    policy = ProximityPolicy(RunSettings(proximity_rule=rule, proximity_cooldown_s=5.0), d_s=50.0, d_plan=70.0,
                             replan_floor_m=150.0)
    plans = {0: _Line(pos[0], vel[0]), 1: _Line(pos[1], vel[1])}  # planned as flown: 30 m < d_s + floor
    heights = {0: 500.0, 1: 500.0, 2: 500.0}
    args = (pos, vel, np.arange(3), [0, 1, 2], plans, heights, [0, 1, 2])
    assert policy.select(1.0, *args, due=[]) == [0, 1]
    assert policy.select(3.0, *args, due=[]) == []          # within the cooldown
    assert policy.select(6.0, *args, due=[1]) == [0]        # 1 re-plans on schedule anyway
    assert policy.select(11.0 - 1e-12, *args, due=[]) == [0, 1]


@pytest.mark.parametrize("change, expected", [
    ({"replanning": False}, []), ({"proximity_horizon_s": 0.0}, []), ({"proximity_start_s": 20.0}, []),
    ({"proximity_distance_m": 25.0}, []),   # the pair's closest approach, 30 m, is outside 25 m
    ({"proximity_distance_m": 40.0}, [0, 1]),
])
def test_policy_switches(change, expected):
    pos, vel = _head_on()
    policy = ProximityPolicy(RunSettings(**change), d_s=50.0, d_plan=70.0, replan_floor_m=150.0)
    plans = {0: _Line(pos[0], vel[0]), 1: _Line(pos[1], vel[1])}
    assert policy.select(1.0, pos, vel, np.arange(3), [0, 1, 2], plans, {0: 500.0, 1: 500.0, 2: 500.0},
                         [0, 1, 2], []) == expected


def test_policy_leaves_agents_below_the_replanning_floor():
    pos, vel = _head_on()
    policy = ProximityPolicy(RunSettings(), d_s=50.0, d_plan=70.0, replan_floor_m=150.0)
    plans = {0: _Line(pos[0], vel[0]), 1: _Line(pos[1], vel[1])}
    got = policy.select(1.0, pos, vel, np.arange(3), [0, 1, 2], plans, {0: 149.0, 1: 500.0, 2: 500.0}, [0, 1, 2], [])
    assert got == [1]
