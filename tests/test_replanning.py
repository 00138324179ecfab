"""Collision detection, sequential replanning and the centralized baseline (eq. 8, 22-25)
against closed forms, brute force and the dense absolute clock."""

import json
import math

import numpy as np
import pytest

from paraswarm.models import KinematicModel
from paraswarm.planning.centralized import plan_centralized
from paraswarm.planning.collocation import radau_basis
from paraswarm.planning.conflicts import close_pairs, detect_conflicts, min_distances_to, separation_history
from paraswarm.planning.landing import LandingOCP, LandingSettings
from paraswarm.planning.obstacles import LANDED_DROP, pair
from paraswarm.loop.coordinated import plan_initial
from paraswarm.planning.replanning import ReplanRecord, ReplanSettings, SequentialReplanner, replan_order, replan_passes
from paraswarm.planning.trajectory import KinematicTrajectory
from paraswarm.scenario import ScenarioError, load_scenario
from paraswarm.scenario.generator import generate_mass_drop, landing_points

#: ``paraswarm plan`` options of the paper's planning comparison: no planning buffer over d_s.
PAPER_PLANNING = ("--set", "replan.buffer_m=0", "--set", "replan.request_margin_m=0")


def straight(p0, v, duration, t0=0.0, elements=5):
    """A straight constant-velocity trajectory (the collocation polynomial is exact)."""
    basis = radau_basis(3)
    ocp_t = np.concatenate([[0.0], ((np.arange(elements)[:, None] + basis.tau[1:][None, :]) / elements).ravel()])
    t = ocp_t * duration
    nodes = np.c_[p0[0] + v[0] * t, p0[1] + v[1] * t, p0[2] + v[2] * t, np.zeros_like(t)]
    return KinematicTrajectory(t0=t0, duration=duration, nodes=nodes, controls=np.zeros(elements), basis=basis)


# ------------------------------------------------------------------- detection
def test_head_on_pair_closed_form():
    # Two vehicles 20 m apart laterally, closing head-on at 30 m/s: closest 20 m at t = 10 s.
    a = straight((-150.0, 0.0, 500.0), (15.0, 0.0, -5.0), 20.0)
    b = straight((150.0, 20.0, 500.0), (-15.0, 0.0, -5.0), 20.0)
    rep = detect_conflicts([a, b], d_s=50.0)
    assert len(rep.conflicts) == 1
    c = rep.conflicts[0]
    assert (c.i, c.j) == (0, 1) and c.min_distance_m == pytest.approx(20.0, abs=1e-6)
    assert c.time_s == pytest.approx(10.0, abs=1e-9)
    assert rep.involved == [0, 1] and rep.min_separation_m == pytest.approx(20.0, abs=1e-6)
    assert detect_conflicts([a, b], d_s=19.0).clean


def test_landed_parafoil_is_not_a_conflict_and_clock_is_absolute():
    # b lands (trajectory ends) at 8 s, before the crossing at 10 s.
    a = straight((-150.0, 0.0, 500.0), (15.0, 0.0, -5.0), 20.0)
    b = straight((150.0, 0.0, 500.0), (-15.0, 0.0, -5.0), 8.0)
    rep = detect_conflicts([a, b], d_s=50.0)
    assert rep.clean
    # closest while both airborne: at 8 s the gap is 300 - 30 * 8 = 60 m
    assert rep.min_separation_m == pytest.approx(60.0, abs=1e-6)
    h = separation_history([a, b], dt=0.1)
    assert np.allclose(h.t / 0.1, np.round(h.t / 0.1)) and np.all(np.isnan(h.distance[0, h.t > 8.0 + 1e-9]))


def test_detection_matches_brute_force_and_orders_by_cost(rng):
    trajs = [straight(rng.uniform(-200, 200, 3) + [0, 0, 600], rng.uniform(-15, 15, 3) * [1, 1, 0] + [0, 0, -8],
                      rng.uniform(30, 60)) for _ in range(7)]
    costs = rng.uniform(0, 1, 7)
    rep = detect_conflicts(trajs, d_s=80.0, costs=costs)
    t = np.round(np.arange(0, 60.01, 0.1), 10)
    brute = set()
    for i in range(7):
        for j in range(i + 1, 7):
            m = (t <= min(trajs[i].t_final, trajs[j].t_final) + 1e-9)
            d = np.linalg.norm(trajs[i].state(t[m])[:, :3] - trajs[j].state(t[m])[:, :3], axis=1)
            if d.min() < 80.0:
                brute.add((i, j))
    assert {(c.i, c.j) for c in rep.conflicts} == brute
    assert [costs[m] for m in rep.involved] == sorted(costs[m] for m in rep.involved)
    dm = min_distances_to(trajs, 0)
    for c in rep.conflicts:
        if c.i == 0:
            assert dm[c.j] == pytest.approx(c.min_distance_m)


def _brute(trajs, d_s, dt=0.1, t_start=None):
    """Every pair at every tick of the absolute clock, straight from ``state``."""
    t_lo = min(tr.t0 for tr in trajs) if t_start is None else t_start
    k = np.arange(int(np.ceil(t_lo / dt - 1e-9)), int(np.floor(max(tr.t_final for tr in trajs) / dt + 1e-9)) + 1)
    t = k * dt
    out, best = {}, (np.inf, None)
    for i in range(len(trajs)):
        for j in range(i + 1, len(trajs)):
            m = ((t >= trajs[i].t0 - 1e-9) & (t <= trajs[i].t_final + 1e-9) & (t >= trajs[j].t0 - 1e-9)
                 & (t <= trajs[j].t_final + 1e-9))
            if not m.any():
                continue
            diff = trajs[i].state(t[m])[:, :3] - trajs[j].state(t[m])[:, :3]
            d = np.linalg.norm(diff, axis=1)
            q = int(np.argmin(d))
            if d[q] < d_s:
                out[(i, j)] = (d[q], t[m][q])
            if d[q] < best[0]:
                best = (d[q], (i, j))
    return out, best


@pytest.mark.parametrize("seed", range(6))
def test_swept_detection_finds_the_brute_force_conflicts(seed):
    """The windowed broad phase finds exactly the conflicts (pair, distance, time) and the
    smallest separation of testing every pair at every tick, for staggered starts and
    a present time."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 40))
    trajs = [straight(rng.uniform(-400, 400, 3) * [1, 1, 0] + [0, 0, 800 + rng.uniform(-60, 60)],
                      rng.uniform(-14, 14, 3) * [1, 1, 0] + [0, 0, -6], rng.uniform(15, 90), t0=float(rng.uniform(0, 25)))
             for _ in range(n)]
    d_s = float(rng.uniform(30, 120))
    t_start = None if seed % 2 else float(rng.uniform(0, 30))
    rep = detect_conflicts(trajs, d_s, t_start=t_start)
    brute, (d_min, pair_min) = _brute(trajs, d_s, t_start=t_start)
    assert {(c.i, c.j) for c in rep.conflicts} == set(brute)
    for c in rep.conflicts:
        assert c.min_distance_m == pytest.approx(brute[(c.i, c.j)][0], abs=1e-9)
        assert c.time_s == pytest.approx(brute[(c.i, c.j)][1], abs=1e-9)
    assert rep.min_separation_m == pytest.approx(d_min, abs=1e-9) and rep.min_separation_pair == pair_min


def test_close_pairs_radius_and_windows_do_not_change_the_answer(rng):
    trajs = [straight(rng.uniform(-300, 300, 3) * [1, 1, 0] + [0, 0, 600], rng.uniform(-15, 15, 3) * [1, 1, 0]
                      + [0, 0, -5], 60.0) for _ in range(25)]
    ref = close_pairs(trajs, 90.0, window=1)  # one tick per window: every pair's every tick is a box
    for window in (2, 7, 32, 1000):
        got = close_pairs(trajs, 90.0, window=window)
        assert np.array_equal(got[0], ref[0]) and np.allclose(got[1], ref[1]) and np.allclose(got[2], ref[2])
    assert np.all(ref[1] < 90.0) and len(ref[0]) > 0


@pytest.mark.parametrize("order, expected", [("ascending", [2, 0, 1]), ("descending", [1, 0, 2]),
                                             ("id", [0, 1, 2])])
def test_replan_order(order, expected):
    assert replan_order([1, 0, 2], [0.5, 0.9, 0.1], order) == expected
    assert sorted(replan_order([1, 0, 2], [0.5, 0.9, 0.1], "random", np.random.default_rng(1))) == [0, 1, 2]


@pytest.mark.parametrize("kw, msg", [({"d_s": 0.0}, "d_s"), ({"order": "cost"}, "order"),
                                     ({"max_passes": 0}, "max_passes"), ({"relevance_radius_m": 10.0}, "relevance")])
def test_replan_settings_reject_bad_values(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ReplanSettings(**kw)


@pytest.mark.parametrize("kw", [{"avoidance_elastic_weight": -1.0}, {"avoidance_buffer_weight": -1.0},
                                {"avoidance_form": "cube"}, {"avoidance_tol": 0.0}, {"tol": -1e-8}])
def test_landing_settings_reject_bad_avoidance_values(kw):
    with pytest.raises(ValueError, match=f"LandingSettings.{next(iter(kw))}"):
        LandingSettings(**kw)


def test_avoidance_solve_rejects_a_negative_soft_tier():
    ocp = LandingOCP(n_obstacles=1)
    problem, other = _head_on(ocp, 400.0)
    with pytest.raises(ValueError, match="soft_m"):
        ocp.solve(problem, frozen=[other], d_s=50.0, soft_m=-1.0)


# ------------------------------------------------------------------ replanning
@pytest.fixture(scope="module")
def paper_plan():
    """The paper scenario's plans to the assigned points at t0, before any replanning."""
    sc = load_scenario("paper")
    return plan_initial(sc, sc.settings.replace(run={"replanning": False}))[0]


@pytest.mark.parametrize("form", ["halfspace", "ball"])
def test_sequential_replanning_removes_the_paper_conflict(paper_plan, form):
    before = detect_conflicts([s.trajectory for s in paper_plan.final_solutions], 50.0)
    assert not before.clean and before.min_separation_m < 50.0  # the paper: one pair, 32.89 m
    rp = SequentialReplanner(LandingSettings(avoidance_form=form),
                             ReplanSettings(d_s=50.0, buffer_m=0.0, request_margin_m=0.0))
    res = rp.replan(paper_plan.final_solutions)
    assert res.clean and not res.failures
    # Independent check on a finer clock than the one the replanner used.
    fine = detect_conflicts([s.trajectory for s in res.solutions], 50.0, dt=0.02)
    assert fine.clean and fine.min_separation_m >= 50.0
    for i in res.replanned:
        sol = res.solutions[i]
        assert sol.success and sol.reachable  # landing kept: the detour costs energy, not accuracy
        assert sol.control_energy > paper_plan.final_solutions[i].control_energy
    untouched = set(range(6)) - set(res.replanned)
    for i in untouched:
        assert res.solutions[i] is paper_plan.final_solutions[i]


def test_frozen_obstacle_interpolation_is_exact_within_the_trust_region(paper_plan):
    """The obstacle samples of eq. 24 at T in the window equal the frozen trajectory
    evaluated at tau_c T (the interpolation in T is exact at the samples)."""
    ocp = LandingOCP(n_obstacles=1)
    tr = paper_plan.final_solutions[1].trajectory
    Tc = tr.duration - 0.5  # the window reaches past the obstacle's touchdown
    P = ocp.obstacles.parameter_values([tr], 0.0, 50.0, Tc, 1.0)
    M = ocp.settings.avoidance_window_samples
    tau = ocp.checks.times(1.0)
    Q = ocp.obstacles.parameters.unpack(P)["samples[0]"]  # (M, n, 3)
    assert Q.shape == (M, len(tau), 3)
    Tm = Tc + np.linspace(-1.0, 1.0, M)
    for m in range(M):
        t = tau * Tm[m]
        expected = tr.state(t)[:, :3]
        expected[t > tr.t_final, 2] -= LANDED_DROP * 50.0  # landed: no longer an obstacle
        np.testing.assert_allclose(Q[m], expected, atol=1e-9)
    assert np.any(tau * Tm[-1] > tr.t_final)


def test_failed_subproblems_keep_previous_trajectories(paper_plan):
    rp = SequentialReplanner(LandingSettings(max_iter=1, avoidance_max_iter=1), ReplanSettings(d_s=50.0, buffer_m=0.0, request_margin_m=0.0, max_passes=2))
    res = rp.replan(paper_plan.final_solutions)
    assert res.failures and all(r.kept_previous for r in res.failures)
    assert all(f.status != "Solve_Succeeded" for f in res.failures)
    assert [s.trajectory for s in res.solutions] == [s.trajectory for s in paper_plan.final_solutions]
    assert not res.clean and res.passes == 1  # reported, bounded (a failed sub-problem is not posed again)


@pytest.mark.parametrize("moves", [False, True])
def test_an_unchanged_subproblem_is_not_posed_again_in_the_round(moves):
    """A sub-problem whose answer leaves the conflict (within the tolerance) is posed again
    in the next pass only if an obstacle's trajectory changed since: the same problem
    would return the same answer."""
    ocp = LandingOCP()
    T = 60.0
    a = _straight(ocp, (-480.0, 0.0, 1000.0), 0.0, T)
    b = _straight(ocp, (0.0, -480.0, 1000.0), math.pi / 2, T)  # crossing at t = 30 s
    trajs, calls = [a, b], []

    def solve_one(k, obstacles, pass_index):
        calls.append((k, pass_index))
        # "b" moves (a new, equally conflicting trajectory) in the first pass; every other
        # answer is an equal copy (a pair at a fixed point returns new objects, same plans)
        x, y, h, psi = trajs[k].nodes[0]
        shift = 10.0 if moves and k == 1 and pass_index == 0 else 0.0
        new = _straight(ocp, (x, y - shift, h), float(psi), T)
        rec = ReplanRecord(k, pass_index, obstacles, True, "stub", 1, 0.0, 1.0, 1.0, False, shortfall_m=0.0)
        return rec, new, 1.0

    res = replan_passes(trajs, [1.0, 2.0], ReplanSettings(d_s=50.0, buffer_m=0.0, request_margin_m=0.0, max_passes=3), solve_one)
    assert not res.conflicts_after.clean and res.passes == 3
    if moves:  # pass 2: a re-solves (b moved after a's solve), b not (a did not move); pass 3: neither
        assert calls == [(0, 0), (1, 0), (0, 1)]
    else:
        assert calls == [(0, 0), (1, 0)]
        assert sum(r.status == "skipped: unchanged sub-problem" for r in res.records) == 4


def test_centralized_paired_by_index_versus_aligned(paper_plan):
    """Eq. 8 on the two conflicting parafoils: on the common clock the result is clean on
    the dense clock; paired by collocation index the constraint is not about the same
    instants (the measured separation is whatever it happens to be)."""
    sols = [paper_plan.final_solutions[2], paper_plan.final_solutions[3]]
    aligned = plan_centralized(sols, 50.0, aligned=True, max_time_s=60)
    assert aligned.success and aligned.conflicts.clean
    assert aligned.conflicts.min_separation_m >= 50.0 and aligned.max_time_shift_s < 0.5
    paired = plan_centralized(sols, 50.0, aligned=False, max_time_s=60)
    assert paired.success
    # by-index pairing: nodes k of both are at tau_k T_i and tau_k T_j, T_i != T_j
    assert abs(sols[0].trajectory.duration - sols[1].trajectory.duration) > 1.0


def test_centralized_cluster_with_the_others_frozen(paper_plan):
    """Eq. 8 restricted to the conflicting pair, the other four frozen as moving
    obstacles: the pair is separated from each other and from every frozen parafoil on
    the dense clock, and the frozen trajectories are returned unchanged in the check."""
    sols = paper_plan.final_solutions
    frozen = [sols[k].trajectory for k in (0, 1, 4, 5)]
    res = plan_centralized([sols[2], sols[3]], 50.0, aligned=True, max_time_s=60, frozen=frozen)
    assert res.success
    fine = detect_conflicts([s.trajectory for s in res.solutions] + frozen, 50.0, dt=0.02)
    assert fine.clean and res.conflicts.min_separation_m >= 50.0
    with pytest.raises(ValueError, match="aligned"):
        plan_centralized([sols[2], sols[3]], 50.0, aligned=False, frozen=frozen)


# ----------------------------------------------------------------- generator/CLI
def test_generator_makes_a_valid_mass_drop():
    sc = generate_mass_drop(24, seed=2)
    assert sc.n == 24 and len(sc.landing.points) == 24
    x0 = sc.initial_states()
    d = np.linalg.norm(x0[:, None, :3] - x0[None, :, :3], axis=2) + np.eye(24) * 1e9
    assert d.min() >= 50.0  # nobody starts in conflict
    pts = sc.landing.points_array()
    dp = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(24) * 1e9
    assert dp.min() >= 80.0 - 1e-6 and np.max(np.hypot(pts[:, 0], pts[:, 1])) <= sc.landing.area_radius
    assert generate_mass_drop(24, seed=2).initial_states().tolist() == x0.tolist()  # reproducible


@pytest.mark.parametrize("layout", ["rings", "grid"])
def test_landing_point_layouts(layout):
    pts = np.array(landing_points(30, 50.0, layout, 400.0))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(30) * 1e9
    assert len(pts) == 30 and d.min() >= 50.0 - 1e-9


def test_generator_rejects_bad_input():
    with pytest.raises(ScenarioError, match="safety distance"):
        generate_mass_drop(6, spacing_m=20.0)
    with pytest.raises(ScenarioError, match="point-spacing"):
        generate_mass_drop(60, point_spacing_m=100.0)


def test_cli_scenario_generate_and_plan_none(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    path = tmp_path / "drop.toml"
    res = CliRunner().invoke(main, ["scenario", "generate", "--n", "4", "--seed", "1", "--out", str(path)])
    assert res.exit_code == 0, res.output
    assert load_scenario(str(path)).n == 4
    res = CliRunner().invoke(main, ["plan", str(path), "--out", str(tmp_path / "p"), "--method", "none"])
    assert res.exit_code == 0, res.output
    plan = json.loads((tmp_path / "p" / "plan.json").read_text())
    for key in ("conflicts_before", "conflicts_after", "min_separation_m", "replanned", "total_control_energy"):
        assert key in plan
    assert plan["conflicts_before"] == plan["conflicts_after"] and plan["replanned"] == []
    assert (tmp_path / "p" / "plan_distances.png").stat().st_size > 0
    assert math.isclose(plan["total_control_energy"], sum(t["control_energy"] for t in plan["trajectories"]))


def test_cli_plan_sequential_reports_replanning(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    res = CliRunner().invoke(main, ["plan", "paper", "--out", str(tmp_path), "--order", "descending",
                                    *PAPER_PLANNING])
    assert res.exit_code == 0, res.output
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["conflicts_before"] and not plan["conflicts_after"]
    assert plan["min_separation_m"] >= 50.0 and plan["replanned"]
    assert plan["timing_s"]["replanning"] > 0 and plan["coordination"]["order"] == "descending"


# ------------------------------------------------ eq. 24 rows in the closed loop's geometry
def _straight(ocp, x0, psi, T, v_h=16.0, v_d=10.0, t0=0.0):
    """A constant-heading glide as a collocation trajectory (exact: linear in time)."""
    t = ocp.node_times(T)
    nodes = np.column_stack([x0[0] + v_h * np.cos(psi) * t, x0[1] + v_h * np.sin(psi) * t, x0[2] - v_d * t,
                             np.full_like(t, psi)])
    return KinematicTrajectory(t0=t0, duration=T, nodes=nodes, controls=np.zeros(ocp.settings.elements),
                               basis=ocp.basis)


def test_halfspace_rows_are_horizontal_and_take_out_the_vertical_separation():
    """Both altitudes are fixed by the clock (eq. 10): a pair crossing 30 m apart in
    altitude needs sqrt(d^2 - dz^2) horizontally, on one side for the whole encounter;
    a pair more than d apart in altitude has no active row."""
    ocp = LandingOCP(n_obstacles=1)
    d, T = 50.0, 60.0
    own = _straight(ocp, (-480.0, 0.0, 1000.0), 0.0, T)                    # eastbound
    tau = ocp.checks.times(T)
    for dz, active in ((30.0, True), (60.0, False)):
        other = _straight(ocp, (0.0, -480.0, 1000.0 - dz), math.pi / 2, T)  # northbound, crossing at t = 30 s
        n, need = ocp.obstacles.halfspace_rows(*pair(own, other, tau, d), tau, np.full(tau.size, d))
        n = n.reshape(-1, 3)
        far = tau > 15.0  # beyond the near-term recovery cap
        if active:
            assert np.all(n[:, 2] == 0.0)
            np.testing.assert_allclose(np.linalg.norm(n[:, :2], axis=1), 1.0)
            np.testing.assert_allclose(need[far], np.sqrt(d ** 2 - dz ** 2), rtol=1e-9)
            close = np.abs(tau - 30.0) < 2.0  # the crossing: the current plans pass within d_h
            assert close.any() and np.allclose(n[close, :2], n[close][0, :2])  # one side for the encounter
            rel_v = np.array([16.0, -16.0]) / math.hypot(16.0, 16.0)
            assert abs(n[close][0, :2] @ rel_v) < 1e-6  # across the relative velocity: pass, don't stop
        else:
            np.testing.assert_allclose(np.abs(n[:, 2]), 1.0)
            np.testing.assert_allclose(need, dz / 2.0)


def _head_on(ocp, gap, T=40.0):
    """Two parafoils at one altitude flying at each other, ``gap`` m apart."""
    own = _straight(ocp, (0.0, 0.0, 500.0), 0.0, T)
    other = _straight(ocp, (gap, 0.0, 500.0), math.pi, T)
    model = KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07)
    from paraswarm.planning.landing import LandingProblem
    end = own.state(T)[0]
    problem = LandingProblem(x0=(0.0, 0.0, 500.0, 0.0), model=model, target=(end[0], end[1]), z_f=100.0, psi_f=0.0)
    return problem, other


def test_elastic_rows_report_an_unavoidable_shortfall_where_hard_rows_fail():
    """Head-on at 32 m/s closing from 200 m: no turn opens 50 m in time. With eq. 24
    hard, IPOPT stops at its iteration limit; elastic, it converges to the plan with the
    least shortfall and says so (and, from 400 m, where 50 m can be opened, converges
    with none)."""
    settings = dict(avoidance_recovery_mps2=50.0)  # demand the full d_s at once (no recovery cap)
    base = LandingOCP()
    out = {}
    for gap in (200.0, 400.0):
        for name, w in (("elastic", 100.0), ("hard", 0.0)):
            ocp = LandingOCP(LandingSettings(avoidance_elastic_weight=w, **settings), n_obstacles=1)
            problem, other = _head_on(ocp, gap)
            out[gap, name] = (ocp.solve(problem, warm=base.solve(problem), frozen=[other], d_s=50.0), other)
    assert not out[200.0, "hard"][0].success
    e, other = out[200.0, "elastic"]
    assert e.success and e.separation_shortfall_m > 10.0
    t = np.arange(0.1, 40.0, 0.1)
    dist = np.linalg.norm(e.trajectory.state(t)[:, :3] - other.state(t)[:, :3], axis=1)
    assert 10.0 < dist.min() < 50.0 - e.separation_shortfall_m + 5.0  # real, within the check spacing
    e, other = out[400.0, "elastic"]
    dist = np.linalg.norm(e.trajectory.state(t)[:, :3] - other.state(t)[:, :3], axis=1)
    assert e.success and e.separation_shortfall_m < 1e-3 and dist.min() > 50.0


def test_buffer_tier_is_paid_per_row():
    """A neighbour glides beside us 62 m away to a point 62 m from ours, 8 m inside a
    70 m demand whose last 20 m are the buffer: the intrusion at the end cannot be
    planned away. With a buffer slack per row, summed, every check point it clears is
    worth a detour, and the plan pays for it with landing miss."""
    from paraswarm.planning.landing import LandingProblem
    ocp = LandingOCP(n_obstacles=1)
    T = 40.0
    own = _straight(ocp, (0.0, 0.0, 500.0), 0.0, T)
    other = _straight(ocp, (0.0, 62.0, 500.0), 0.0, T)
    end = own.state(T)[0]
    problem = LandingProblem(x0=(0.0, 0.0, 500.0, 0.0), model=KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07),
                             target=(end[0], end[1]), z_f=100.0, psi_f=0.0)
    sol = ocp.solve(problem, warm=LandingOCP().solve(problem), frozen=[other], d_s=70.0, soft_m=20.0)
    assert sol.success and 0.0 < sol.separation_shortfall_m <= 8.0 + 1e-6
    y = sol.trajectory.state(np.linspace(0.0, T, 401))[:, 1]
    miss = np.max(np.abs(sol.terminal_miss[:3]))
    assert np.max(np.abs(y)) > 15.0 and miss > 1.5


def test_elastic_rows_change_nothing_where_eq24_can_be_met(paper_plan):
    """Where eq. 24 can be met the exact l1 penalty returns the hard problem's solution."""
    sols = {}
    for w in (100.0, 0.0):
        rp = SequentialReplanner(LandingSettings(avoidance_elastic_weight=w), ReplanSettings(d_s=50.0, buffer_m=0.0, request_margin_m=0.0))
        sols[w] = rp.replan(paper_plan.final_solutions)
    assert sols[100.0].clean and sols[0.0].clean and sols[100.0].replanned == sols[0.0].replanned
    for i in sols[0.0].replanned:
        a, b = sols[100.0].solutions[i], sols[0.0].solutions[i]
        assert a.separation_shortfall_m < 1e-3
        np.testing.assert_allclose(a.trajectory.nodes, b.trajectory.nodes, atol=0.05)
        assert a.control_energy == pytest.approx(b.control_energy, rel=1e-4)


def test_restart_from_the_plain_plans_finds_the_other_side_of_a_neighbour():
    """Our point lies across the path of a neighbour gliding beside us 45 m to the left.
    Started from the current plan (the left turn into it), eq. 25 in either form
    crosses within 10 m of it to land; started again from the plans without obstacles
    (landing.avoidance_restart), the right turn round keeps d_s once the recovery has
    opened it and gives up the landing: the plan kept is the one with the least
    intrusion into d_s on the dense clock. A solve that keeps d_s is not started
    again (the same plan, the same iterations)."""
    from paraswarm.planning.landing import LandingProblem
    from paraswarm.planning.replanning import AvoidanceSolver, intrusion_ms
    problem = LandingProblem(x0=(0.0, 0.0, 700.0, 0.0), model=KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07),
                             target=(-300.0, 300.0), z_f=0.0, psi_f=math.pi / 2)
    plain = LandingOCP().solve_best_branch(problem)
    t = np.linspace(0.0, 70.0, 3501)
    out, far_runs = {}, []
    for restart in (False, True):
        solver = AvoidanceSolver(LandingSettings(avoidance_restart=restart))
        beside = _straight(solver.ocp(1), (0.0, 45.0, 700.0), 0.0, 80.0)
        sol, _, _ = solver.solve(plain, [beside], 50.0, 0.0)
        dist = np.linalg.norm(sol.trajectory.state(t)[:, :3] - beside.state(t)[:, :3], axis=1)
        out[restart] = sol, dist, intrusion_ms(sol.trajectory, [beside], 50.0)
        far = _straight(solver.ocp(1), (0.0, -400.0, 700.0), 0.0, 80.0)  # never near: nothing to restart
        far_runs.append(solver.solve(plain, [far], 50.0, 0.0))
    (old, d_old, i_old), (new, d_new, i_new) = out[False], out[True]
    assert old.success and old.separation_shortfall_m > 30.0 and d_old.min() < 10.0
    assert np.max(np.abs(old.terminal_miss[:3])) < 1.0
    assert new.success and new.separation_shortfall_m < 2.0
    assert d_new.min() >= 45.0 - 1e-6 and d_new[t >= 5.0].min() > 50.0
    assert new.psi_target == pytest.approx(old.psi_target - 2 * math.pi)
    assert i_old > 200.0 and i_new < 0.05 * i_old
    (a, _, it_a), (b, _, it_b) = far_runs
    assert a.separation_shortfall_m < 1e-6 and it_a == it_b
    np.testing.assert_array_equal(a.w, b.w)


@pytest.mark.parametrize("gap, expected", [(40.0, 10.0 * 10.0), (50.0, 0.0), (20.0, 30.0 * 10.0)])
def test_intrusion_is_the_time_integral_of_the_shortfall(gap, expected):
    """Two parallel straight glides ``gap`` apart for 10 s against d = 50 m: the
    intrusion is (50 - gap) m for 10 s (the clock's end points: one extra tick)."""
    from paraswarm.planning.replanning import intrusion_ms
    ocp = LandingOCP(n_obstacles=1)
    a = _straight(ocp, (0.0, 0.0, 500.0), 0.0, 10.0)
    b = _straight(ocp, (0.0, gap, 500.0), 0.0, 10.0)
    got = intrusion_ms(a, [b], 50.0, dt=0.25)
    assert got == pytest.approx(expected + (50.0 - gap) * 0.25 * (gap < 50.0), rel=1e-9)
    assert intrusion_ms(a, [], 50.0) == 0.0


@pytest.mark.parametrize("form", ["ball", "halfspace"])
def test_separation_shortfall_is_in_metres_for_both_forms(form):
    """The reported shortfall of a plan, computed directly from the trajectories: for the
    ball, the largest (demanded - actual) distance at the check points; for the
    half-space, an inner approximation, at least that and at most the demand (a
    head-on pair at one altitude)."""
    ocp = LandingOCP(LandingSettings(avoidance_form=form, avoidance_recovery_mps2=50.0), n_obstacles=1)
    problem, other = _head_on(ocp, 400.0)
    plan = LandingOCP().solve(problem)
    T = plan.trajectory.duration
    P = ocp.parameters(problem, plan.psi_target,
                       ocp.obstacles.parameter_values([other], 0.0, 50.0, T, 1.0, plan.trajectory))
    tau = ocp.checks.times(T)
    demand = ocp.obstacles.required_distance(*pair(plan.trajectory, other, tau, 50.0), tau, 50.0)
    dist = np.linalg.norm(plan.trajectory.state(tau)[:, :3] - other.state(tau)[:, :3], axis=1)
    expected = max(0.0, float(np.max(demand - dist)))
    assert expected > 40.0  # the straight plans collide
    got = ocp.shortfall_m(ocp.fit(plan.w), P)
    if form == "ball":
        assert got == pytest.approx(expected, rel=1e-6)
    else:
        assert expected - 1e-6 <= got <= float(np.max(demand)) + 1e-6


def test_independent_groups_replan_in_waves_with_the_sequential_answer():
    """Two conflicting pairs 5 km apart are independent groups: each wave poses one
    sub-problem of each (a batch of two), no sub-problem sees the other group, and the
    result equals the one-by-one pass."""
    def trajs():
        return [straight((x, y, 800.0), (10.0, 0.0, -5.0), 60.0) for x in (0.0, 5000.0) for y in (0.0, 30.0)]

    def run(batched):
        tr, costs, waves, seen = trajs(), [0.1, 0.2, 0.3, 0.4], [], []

        def solve_one(b, obstacles, pass_index):
            seen.append((b, tuple(obstacles)))
            old = tr[b]
            shift = [0.0, 300.0 * (b % 2 * 2 - 1), 0.0, 0.0]
            moved = KinematicTrajectory(old.t0, old.duration, old.nodes + shift, old.controls, old.basis)
            rec = ReplanRecord(b, pass_index, obstacles, True, "ok", 1, 0.0, costs[b], costs[b] + 0.1, False)
            return rec, moved, costs[b] + 0.1

        def solve_batch(jobs):
            waves.append([j[0] for j in jobs])
            return [solve_one(*j) for j in jobs]

        res = replan_passes(tr, costs, ReplanSettings(d_s=50.0), solve_one,
                            solve_batch=solve_batch if batched else None)
        return tr, res, waves, seen

    tr_b, res_b, waves, seen = run(True)
    tr_s, res_s, _, _ = run(False)
    assert res_b.conflicts_after.clean and res_b.replanned == [0, 2] and waves == [[0, 2]]
    assert all(set(obs) <= ({0, 1} if b < 2 else {2, 3}) for b, obs in seen)
    for a, b in zip(tr_b, tr_s):
        np.testing.assert_array_equal(a.nodes, b.nodes)
