"""Injected faults (paraswarm.scenario.faults, paraswarm.loop.faults, paraswarm.sim.vehicle_faults): the [[fault]] tables
validated at the boundary and carried by campaigns, each kind acting where it acts, the
coordinator's rejection of corrupt replies, and the closed loop's answers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from paraswarm.coordination.events import EventLog
from paraswarm.coordination.messages import TrajectoryMsg, valid_reply
from paraswarm.loop.faults import FaultInjector, corrupted
from paraswarm.sim.vehicle_faults import VehicleFaults, canopy_params
from paraswarm.models import ParafoilParams, glide
from paraswarm.models.sixdof import state_index
from paraswarm.scenario import ScenarioError, load_scenario, loads_scenario
from paraswarm.scenario.faults import FAULT_KINDS, FAULT_PARAMETERS, FaultError, parse_faults
from paraswarm.scenario.io import dumps_scenario

N = 6

#: The yaw rate's place in the 6-DOF state.
(R,) = state_index("r")


def _one(**kw):
    return parse_faults([kw], N)[0]


@pytest.mark.parametrize("table, field", [
    ({"kind": "agent_off", "parafoil": 1, "t_start_s": 0.0}, r"fault\[1\].kind.*did you mean 'agent-off'"),
    ({"kind": "agent-off", "parafoil": 0, "t_start_s": 0.0}, r"fault\[1\].parafoil.*1..6"),
    ({"kind": "agent-off", "parafoil": True, "t_start_s": 0.0}, r"fault\[1\].parafoil"),
    ({"kind": "agent-off", "t_start_s": 0.0}, r"fault\[1\].parafoil.*needs the parafoil"),
    ({"kind": "agent-off", "parafoil": 1}, r"fault\[1\].t_start_s.*required"),
    ({"kind": "agent-off", "parafoil": 1, "t_start_s": math.inf}, r"fault\[1\].t_start_s.*finite"),
    ({"kind": "agent-off", "parafoil": 1, "t_start_s": 1.0, "duration_s": -2.0}, r"fault\[1\].duration_s"),
    ({"kind": "agent-off", "parafoil": 1, "t_start_s": 1.0, "delta_l": 0.2}, r"fault\[1\].delta_l.*not a field"),
    ({"kind": "controls-stuck", "parafoil": 1, "t_start_s": 1.0, "delta_l": 1.2, "delta_r": 0.0},
     r"fault\[1\].delta_l.*\[0, 1\]"),
    ({"kind": "canopy", "parafoil": 1, "t_start_s": 1.0, "sink_factor": 0.8}, r"fault\[1\].sink_factor"),
    ({"kind": "link-drop", "t_start_s": 1.0, "drop_probability": "high"}, r"fault\[1\].drop_probability"),
    ({"kind": "link-delay", "t_start_s": 1.0}, r"fault\[1\].delay_s.*required"),
    ({"kind": "solver-slow", "parafoil": 2, "t_start_s": 1.0, "extra_s": -1.0}, r"fault\[1\].extra_s"),
])
def test_bad_fault_tables_name_the_field(table, field):
    with pytest.raises(FaultError, match=field):
        parse_faults([table], N)


def test_every_kind_parses_with_its_defaults_and_round_trips_through_the_scenario_file():
    tables = []
    for kind in FAULT_KINDS:
        t = {"kind": kind, "parafoil": 2, "t_start_s": 30.0, "duration_s": 12.0}
        for name, (default, lo, hi, _) in FAULT_PARAMETERS[kind].items():
            if default is None:
                t[name] = lo + 0.5 * (min(hi, lo + 2.0) - lo)
        tables.append(t)
    tables.append({"kind": "link-drop", "t_start_s": 0.0, "drop_probability": 0.3})  # every parafoil
    faults = parse_faults(tables, N)
    assert [f.kind for f in faults] == list(FAULT_KINDS) + ["link-drop"]
    assert faults[2].param("sink_factor") == 1.3 and faults[-1].agent is None and faults[-1].hits(4)
    assert faults[0].active(30.0) and faults[0].active(41.9) and not faults[0].active(42.0)
    assert {f.kind for f in faults if f.unhealthy} == {"agent-off", "controls-stuck", "canopy"}
    sc = dataclasses.replace(load_scenario("paper"), faults=faults)
    again = loads_scenario(dumps_scenario(sc))
    assert again.faults == faults


def test_a_scenario_file_with_a_bad_fault_is_refused_at_load():
    text = dumps_scenario(load_scenario("paper")) + '\n[[fault]]\nkind = "canopy"\nparafoil = 9\nt_start_s = 1.0\n'
    with pytest.raises(ScenarioError, match=r"fault\[1\].parafoil"):
        loads_scenario(text)


def test_a_campaign_variant_carries_its_faults_into_every_run_validated_per_scenario(tmp_path):
    from paraswarm.campaign.spec import CampaignError, parse_campaign

    raw = {"name": "f", "scenarios": ["paper"], "seeds": [1, 2],
           "variant": [{"name": "clean"},
                       {"name": "stuck", "faults": [{"kind": "controls-stuck", "parafoil": 3, "t_start_s": 40.0,
                                                      "delta_l": 0.8, "delta_r": 0.1}]}]}
    spec = parse_campaign(raw)
    runs = spec.runs()
    stuck = [r for r in runs if r.variant == "stuck"]
    assert len(stuck) == 2 and all("controls-stuck" in r.scenario_toml for r in stuck)
    assert not any("[[fault]]" in r.scenario_toml for r in runs if r.variant == "clean")
    assert loads_scenario(stuck[0].scenario_toml).faults[0].param("delta_l") == 0.8
    assert len({r.run_id for r in runs}) == 4
    raw["variant"][1]["faults"][0]["parafoil"] = 9
    with pytest.raises(CampaignError, match=r"variant 'stuck'.faults\[1\].parafoil.*1..6"):
        parse_campaign(raw)


def test_stuck_lines_and_a_partly_open_canopy_act_on_the_vehicle():
    inj = VehicleFaults(parse_faults([
        {"kind": "controls-stuck", "parafoil": 1, "t_start_s": 10.0, "duration_s": 5.0, "delta_l": 0.9,
         "delta_r": 0.2},
        {"kind": "canopy", "parafoil": 2, "t_start_s": 3.0}], N), range(N))
    cmd = np.array([0.3, 0.6])
    assert np.array_equal(inj.controls(0, 9.0, cmd), cmd)
    assert np.array_equal(inj.controls(0, 10.0, cmd), [0.9, 0.2]) and np.array_equal(inj.controls(0, 15.0, cmd), cmd)
    assert np.array_equal(inj.controls(1, 4.0, cmd), [0.3, 0.3])  # no asymmetric deflection
    # the degraded canopy sinks sink_factor times faster in the trim glide, and its
    # asymmetric deflection turns it no more
    nominal = ParafoilParams()
    bad = canopy_params(nominal, 1.3)
    assert glide(bad, 0.25).sink_rate / glide(nominal, 0.25).sink_rate == pytest.approx(1.3, rel=1e-4)
    assert bad.S_p < nominal.S_p and bad.C_ldeltaa == 0.0 and bad.C_ndeltaa == 0.0


def test_link_drop_draws_from_the_seed_and_garbage_is_rejected_by_the_coordinator():
    ev = EventLog(None)
    faults = parse_faults([{"kind": "link-drop", "t_start_s": 0.0, "drop_probability": 0.3},
                           {"kind": "garbage", "parafoil": 2, "t_start_s": 5.0}], N)
    a = FaultInjector(faults, 7, ev)
    b = FaultInjector(faults, 7, ev)
    fates = [a.fate(0, float(t)) for t in range(400)]
    assert fates == [b.fate(0, float(t)) for t in range(400)]
    assert 0.22 < fates.count("dropped") / 400 < 0.38
    assert a.fate(1, 10.0) in ("garbage", "dropped") and a.fate(1, 1.0) in ("ok", "dropped")


class _Inner:
    """A transport stand-in that answers every call with the reply ``replies`` has for
    its method and records the calls."""

    n, workers, name, setup_time_s = 6, 1, "stand-in", 0.0

    def __init__(self, replies):
        self.replies, self.calls = replies, []

    def map(self, calls, errors="raise"):
        self.calls.extend(calls)
        return [self.replies[m] for _, m, _ in calls]


def test_the_faulty_link_loses_corrupts_delays_in_flight_replies_and_misses_slow_deadlines(paper_reply):
    from paraswarm.coordination.messages import Command, ControlRequest, GuidanceRequest
    from paraswarm.coordination.transport import Undelivered
    from paraswarm.loop.faults import FaultyLink

    faults = parse_faults([
        {"kind": "link-drop", "parafoil": 1, "t_start_s": 0.0, "drop_probability": 1.0},
        {"kind": "garbage", "parafoil": 2, "t_start_s": 0.0},
        {"kind": "link-delay", "parafoil": 3, "t_start_s": 0.0, "delay_s": 3.0},
        {"kind": "solver-slow", "parafoil": 4, "t_start_s": 0.0, "extra_s": 0.5}], N)
    cmd = Command(agent=0, t_apply=0.0, u_lr=np.zeros(2), solve_time_s=0.6, success=True, late=False)
    inner = _Inner({"guidance": paper_reply, "control": cmd, "overrun": None})
    link = FaultyLink(inner, FaultInjector(faults, 1, EventLog(None)), 1.0)
    x = np.zeros(12)
    out = link.map([(a, "guidance", GuidanceRequest(t=10.0, x=x)) for a in range(5)])
    assert out[0] == Undelivered(agent=0, method="guidance")
    assert valid_reply(out[1], 10.0) == "non-finite trajectory"
    assert out[2] == Undelivered(agent=2, method="guidance", delay_s=3.0)
    assert out[3] is paper_reply and out[4] is paper_reply
    assert link.arrivals(12.9) == [] and link.arrivals(13.0) == [paper_reply] and link.arrivals(20.0) == []
    # the plan at t0 goes over a sound link
    assert link.map([(0, "guidance", GuidanceRequest(t=0.0, x=x))]) == [paper_reply]
    # a solve of 0.6 s made 0.5 s longer ends after the 1 s period: the agent is told
    inner.calls.clear()
    slow, ok = link.map([(3, "control", ControlRequest(t=5.0, x=x)), (4, "control", ControlRequest(t=5.0, x=x))])
    assert slow.late and not ok.late
    assert [(a, m, msg.t) for a, m, msg in inner.calls[2:]] == [(3, "overrun", 5.0)]


@pytest.fixture(scope="module")
def paper_reply():
    from paraswarm.models import KinematicModel
    from paraswarm.planning.landing import LandingOCP, LandingProblem

    sc = load_scenario("paper")
    x = sc.initial_states()[0]
    sol = LandingOCP().solve_best_branch(LandingProblem(x0=(x[0], x[1], x[2], x[5]),
                                                        model=KinematicModel.from_trim(None, 3.0, 0.25),
                                                        target=(0.0, 0.0)))
    return TrajectoryMsg(agent=0, t=0.0, kind="guidance", solution=sol, success=True, status="ok", solve_time_s=0.1)


def test_valid_replies_pass_and_garbage_is_named(paper_reply):
    msg = paper_reply
    assert valid_reply(msg, 0.0, msg.solution) == ""
    assert valid_reply(corrupted(msg), 0.0, msg.solution) == "non-finite trajectory"
    assert valid_reply(msg, -5.0) == "times out of order"  # a reply from the future
    tr = msg.solution.trajectory
    moved = dataclasses.replace(tr, nodes=tr.nodes + np.array([800.0, 0.0, 0.0, 0.0]))
    jump = dataclasses.replace(msg, solution=dataclasses.replace(msg.solution, trajectory=moved))
    assert "jumps 800 m" in valid_reply(jump, 0.0, msg.solution)
    assert valid_reply("not a message", 0.0) == "not a trajectory message"


def _fly_with(sc, faults, seed=4, **run):
    from paraswarm.loop.coordinated import fly
    from paraswarm.report.run import run_summary
    from paraswarm.settings import Settings

    sc = dataclasses.replace(sc, faults=parse_faults(faults, sc.n))
    r = fly(sc, seed, Settings().replace(run={"verify_pricing": False, **run}), only=(0, 3))
    return r, run_summary(r, sc)


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


@pytest.mark.slow
def test_a_dead_computer_a_slow_solver_and_a_bad_link_are_answered_and_counted(paper):
    """Parafoil 1's computer dies at 20 s; parafoil 4's solves take 5 s longer over
    [10, 30) s, its reply at 40 s is garbage and those over [45, 55) s 3 s late. Parafoil 1 holds its
    last command and is declared non-cooperative once silent for two guidance periods;
    every fault and answer is an event and counted; both land."""
    r, s = _fly_with(paper, [
        {"kind": "agent-off", "parafoil": 1, "t_start_s": 20.0},
        {"kind": "solver-slow", "parafoil": 4, "t_start_s": 10.0, "duration_s": 20.0, "extra_s": 5.0},
        {"kind": "garbage", "parafoil": 4, "t_start_s": 40.0, "duration_s": 1.0},
        {"kind": "link-delay", "parafoil": 4, "t_start_s": 45.0, "duration_s": 10.0, "delay_s": 3.0}])
    assert r.complete and np.all(np.isfinite(r.touchdown_time_s))
    ev = r.events
    starts = sorted((e["t"], e["kind"]) for e in ev if e["type"] == "fault" and e["phase"] == "start")
    assert starts == [(10.0, "solver-slow"), (20.0, "agent-off"), (40.0, "garbage"), (45.0, "link-delay")]
    rep1, rep4 = r.reports[0], r.reports[3]
    assert max(rep1.nmpc_t) < 20.0  # asked nothing once off
    t, _, u, _ = r.sim.log.arrays()
    after = (t >= 20.0) & np.isfinite(r.sim.log.arrays()[1][:, 0, 0])
    assert np.all(u[after, 0] == u[np.flatnonzero(t >= 20.0)[0], 0])  # the last command held
    (nc,) = [e for e in ev if e["type"] == "noncooperative"]
    assert nc["agent"] == 1 and 20.0 < nc["t"] <= 41.0 and "no valid guidance reply" in nc["reason"]
    assert s["noncooperative"] == [{"id": 1, "declared_at_s": nc["t"]}]
    late = [tt for tt, lt in zip(rep4.nmpc_t, rep4.recorder.column("nmpc", "late")) if lt]
    assert set(range(10, 30)) <= {round(x) for x in late}
    assert [e["t"] for e in ev if e["type"] == "message_rejected"] == [40.0] and s["rejected_messages"] == 1
    delayed = [e["t"] for e in ev if e["type"] == "message_delayed"]
    assert delayed and all(45.0 <= d < 55.0 for d in delayed)
    assert s["healthy"] == [4] and s["faults"][0]["kind"] == "agent-off"
    assert s["min_separation_healthy_m"] == pytest.approx(s["min_separation_m"])
    assert s["healthy_max_landing_error_m"] == pytest.approx(float(r.landing_error_m[1]))


@pytest.mark.slow
def test_stuck_lines_and_a_torn_canopy_are_flown_by_the_truth_and_declared(paper):
    """Parafoil 4's lines stick at (0.6, 0.3) from 30 s: the simulator flies exactly that;
    parafoil 1's canopy opens partly at 30 s: it flies no asymmetric deflection and sinks
    faster than before. The steering check (effectiveness below 0.5 over 20 s) declares
    both after the fault and within a window of it."""
    r, s = _fly_with(paper, [
        {"kind": "canopy", "parafoil": 1, "t_start_s": 30.0, "sink_factor": 1.3},
        {"kind": "controls-stuck", "parafoil": 4, "t_start_s": 30.0, "delta_l": 0.6, "delta_r": 0.3}],
        steering_effectiveness_min=0.5)
    assert r.complete and np.all(np.isfinite(r.touchdown_time_s))
    t, x, u, _ = r.sim.log.arrays()
    up = np.isfinite(x[:, 1, 0]) & (t >= 30.0)
    assert np.all(u[up, 1] == [0.6, 0.3])
    c = np.isfinite(x[:, 0, 0]) & (t >= 30.0)
    assert np.all(u[c, 0, 0] == u[c, 0, 1])
    def sink(a, b):
        k = (t >= a) & (t <= b)
        return -(x[k, 0, 2][-1] - x[k, 0, 2][0]) / (t[k][-1] - t[k][0])
    assert sink(40.0, 60.0) > 1.15 * sink(10.0, 28.0)
    assert s["healthy"] == [] and s["min_separation_healthy_m"] is None
    declared = {e["agent"]: e for e in r.events if e["type"] == "noncooperative"}
    assert sorted(declared) == [1, 4]
    for e in declared.values():
        assert 30.0 < e["t"] <= 50.0 and "yaw rate follows" in e["reason"]


@pytest.mark.parametrize("turn_rate", [0.0, 0.05, -0.08])
def test_the_beacon_prediction_is_the_glide_of_a_vehicle_holding_its_controls(turn_rate):
    """A vehicle holding its controls: its air velocity turning at a constant rate,
    carried by the wind, sinking at a constant rate; the trajectory matches an
    independent high-accuracy integration and ends at z_f."""
    from scipy.integrate import solve_ivp

    from paraswarm.planning.collocation import radau_basis
    from paraswarm.planning.trajectory import turning_trajectory

    w, v = np.array([3.0, -1.0]), np.array([14.0, 5.0, -9.5])
    tr = turning_trajectory(12.0, (50.0, -20.0, 900.0), v, 10.0, radau_basis(3), wind=w, turn_rate=turn_rate)
    va = v[:2] - w

    def rhs(t, p):
        c, s = math.cos(turn_rate * t), math.sin(turn_rate * t)
        return [w[0] + c * va[0] - s * va[1], w[1] + s * va[0] + c * va[1], v[2]]

    ref = solve_ivp(rhs, (0.0, 100.0), [50.0, -20.0, 900.0], rtol=1e-11, atol=1e-11, dense_output=True)
    ts = np.linspace(0.0, tr.duration, 41)
    np.testing.assert_allclose(tr.state(12.0 + ts)[:, :3], ref.sol(ts).T, atol=1e-2)
    assert tr.duration == pytest.approx(890.0 / 9.5) and tr.state(tr.t_final)[0, 2] == pytest.approx(10.0)


class _Coord:
    def __init__(self, agents):
        self.trajs = {a: None for a in agents}
        self.noncooperative = {}

    def declare_noncooperative(self, a, t, reason):
        self.noncooperative[a] = (t, reason)


@pytest.mark.parametrize("delta_s, delta_a", [(0.25, 0.3), (0.0, 0.6), (0.6, -0.2)])
def test_the_yaw_rate_gain_is_the_steady_turn_of_the_six_dof_model(delta_s, delta_a):
    """The gain times delta_a against the yaw rate the 6-DOF model settles to when
    integrated (RK4, 0.01 s, 40 s) from the straight glide with the deflection held."""
    from paraswarm.models.sixdof import SixDOF, controls_sa_to_lr, rk4_steps
    from paraswarm.models.trim import yaw_rate_gain

    model = SixDOF()
    u = controls_sa_to_lr((delta_s, abs(delta_a)))[::int(np.sign(delta_a))]  # mirrored for a left turn
    x = rk4_steps(lambda x, u, w, p: model.rhs(x, u, w), glide(None, delta_s).state, u, (0.0, 0.0, 0.0), None,
                  0.01, 4000)
    brakes, gains = yaw_rate_gain(None, [delta_s])
    assert brakes.tolist() == [delta_s]
    assert gains[0] * delta_a == pytest.approx(x[R], rel=2e-3)


def _swing(k, amplitude, mean=0.0):
    """The deflections ``(delta_l, delta_r)`` of control period ``k`` about the trim brake
    when delta_a swings with ``amplitude`` (period 15 s) about ``mean``."""
    da = mean + amplitude * np.sin(2 * np.pi * k / 15.0)
    return (0.25, 0.25 + da) if da >= 0 else (0.25 - da, 0.25)


def _monitor_flight(effectiveness, amplitude, offset=0.0, noise=0.002, periods=60, window=20, mean=0.0):
    """The monitor's verdicts over a flight whose commanded delta_a swings with
    ``amplitude`` (period 15 s) about ``mean`` and the trim brake and whose vehicle
    turns at ``effectiveness`` times the commanded rate plus ``offset`` and white
    noise."""
    from paraswarm.coordination.declarations import SteeringMonitor

    mon = SteeringMonitor(None, window, 0.01)
    rng = np.random.default_rng(3)
    out = []
    for k in range(periods):
        u = _swing(k, amplitude, mean)
        mon.command(0, u)
        r = effectiveness * mon.expected(u) + offset + noise * rng.standard_normal()
        out.append(mon.measure(0, r))
    return mon, out


@pytest.mark.parametrize("effectiveness", [1.0, 0.6, 0.0, -0.5])
def test_the_steering_effectiveness_is_the_measured_share_of_the_commanded_yaw_rate(effectiveness):
    _, rho = _monitor_flight(effectiveness, 0.4)
    assert all(r is None for r in rho[:19])  # not before a whole window
    assert all(r == pytest.approx(effectiveness, abs=0.03) for r in rho[19:])


def test_a_straight_glide_is_not_judged_and_stuck_lines_fought_read_negative():
    _, rho = _monitor_flight(0.0, 0.05)  # commanded rates' RMS about 0.004 rad/s
    assert all(r is None for r in rho)
    # lines stuck in a left turn (-0.08 rad/s) that the commands fight with right turns
    _, rho = _monitor_flight(0.0, 0.2, offset=-0.08, mean=0.4)
    assert all(r < -1.0 for r in rho[19:])


@pytest.mark.parametrize("effectiveness, declared", [(1.0, False), (0.6, False), (0.0, True), (-0.5, True)])
def test_a_vehicle_that_does_not_steer_as_commanded_is_declared(effectiveness, declared):
    """run.steering_effectiveness_min 0.5 over 20 s; the vehicle's yaw rate measured as
    in :func:`_monitor_flight`, its agent silent (nothing judged) from 40 s."""
    from paraswarm.coordination.declarations import declare_steering as _steering
    from paraswarm.coordination.declarations import SteeringMonitor
    from paraswarm.settings import RunSettings

    settings = RunSettings(steering_effectiveness_min=0.5, steering_window_s=20.0)
    mon, coord = SteeringMonitor(None, 20, settings.steering_excitation_radps), _Coord([0])
    for k in range(40):
        u = _swing(k, 0.4)
        if k > 0:
            state = np.zeros(12)
            state[R] = effectiveness * mon.expected(prev)
            _steering(coord, float(k), [0], [0], set(), {0: state}, R, mon, settings)
            if k < 20:
                assert not coord.noncooperative
        mon.command(0, u)
        prev = u
    assert (0 in coord.noncooperative) is declared
    if declared:
        assert coord.noncooperative[0][0] == 20.0 and "yaw rate follows" in coord.noncooperative[0][1]
    _steering(coord, 40.0, [0], [0], {0}, {0: np.zeros(12)}, R, mon, settings)
    mon.command(0, prev)
    assert mon.measure(0, 0.0) is None  # a silent agent's window starts again: one pair, not a full window
