"""The coordinator (paraswarm.coordination.coordinator): Algorithm 1's initial plan over
messages against the same plan computed in one process from the planning layer, and the
t0 pipeline that paraswarm plan and the closed loop share."""

import numpy as np
import pytest

from conftest import _specs
from paraswarm.coordination.coordinator import Coordinator
from paraswarm.coordination.events import EventLog
from paraswarm.coordination.transport import InProcessTransport
from paraswarm.models.kinematic import KinematicModel
from paraswarm.planning.allocation import allocate
from paraswarm.planning.conflicts import detect_conflicts
from paraswarm.planning.landing import LandingOCP, LandingProblem
from paraswarm.planning.plan import price_row, solve_assigned
from paraswarm.planning.replanning import ReplanSettings, SequentialReplanner


def _one_process_plan(sc, rp):
    """Eq. 11-25 in one process, straight from the planning layer: reference solves to the
    centre, sensitivity pricing, the Hungarian allocation, the assigned solves, then the
    sequential replanning."""
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    ocp = LandingOCP()
    pts = sc.landing.points_array()
    x = sc.initial_states()

    def problem(i, target):
        return LandingProblem(x0=tuple(x[i, [0, 1, 2, 5]]), model=km, target=tuple(target), z_f=sc.landing.altitude,
                              psi_f=sc.landing.heading, t0=0.0)

    refs = [ocp.solve_best_branch(problem(i, sc.landing.center)) for i in range(sc.n)]
    rows = [price_row(ocp, r, pts) for r in refs]
    R = np.array([r[1] for r in rows])
    assignment = allocate(R)
    sols = [solve_assigned(ocp, problem(i, pts[k]), refs[i], rows[i][0], k) for i, k in enumerate(assignment)]
    before = detect_conflicts([s.trajectory for s in sols], rp.d_plan, rp.clock_dt)
    return R, list(assignment), before, SequentialReplanner(None, rp).replan(sols)


@pytest.mark.slow
def test_coordinator_initial_plan_equals_the_one_process_plan(sc):
    """Algorithm 1 over messages reproduces the one-process computation exactly."""
    ids = list(range(sc.n))
    x = sc.initial_states()
    rp = ReplanSettings(d_s=sc.landing.safety_distance, buffer_m=0.0, request_margin_m=0.0)  # the paper's planning
    R, assignment, before, ref = _one_process_plan(sc, rp)
    with InProcessTransport(_specs(sc, ids)) as tp:
        co = Coordinator(tp, sc.landing.points_array(), rp, EventLog())
        plan = co.initial_plan(0.0, {i: x[i] for i in ids})
    np.testing.assert_allclose(plan.cost_matrix, R, rtol=1e-9)
    assert plan.assignment == assignment
    assert len(plan.conflicts_before.conflicts) == len(before.conflicts) >= 1
    assert plan.conflicts_after.clean and ref.clean
    for a, b in zip(plan.final, ref.solutions):
        np.testing.assert_allclose(a.nodes, b.trajectory.nodes, rtol=1e-7, atol=1e-6)
    types = [e["type"] for e in co.events.events]
    assert types.count("allocation") == 1 and "replan" in types and "conflict" in types


@pytest.mark.slow
def test_paraswarm_plan_is_the_first_plan_the_loop_flies(sc, tmp_path):
    """``paraswarm plan`` writes the plan ``fly`` starts from: plan_initial and the loop
    build their agents and coordinator alike (same cost matrix, assignment and final
    trajectories to the bit), and plan.json holds it."""
    import json

    from click.testing import CliRunner

    from paraswarm.cli import main
    from paraswarm.loop.coordinated import fly, plan_initial

    def stop_after_the_first_period(t, airborne, info):
        raise KeyboardInterrupt  # fly keeps what it has: its t0 plan

    tree = sc.settings
    plan, events = plan_initial(sc, tree)
    run = fly(sc, 1, tree, only=(0,), progress=stop_after_the_first_period)
    assert not run.complete
    np.testing.assert_array_equal(plan.cost_matrix, run.plan.cost_matrix)
    assert plan.assignment == run.plan.assignment
    for a, b in zip(plan.final, run.plan.final):
        np.testing.assert_array_equal(a.nodes, b.nodes)
    assert any(e["type"] == "allocation" for e in events)
    res = CliRunner().invoke(main, ["plan", "paper", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "plan.json").read_text())
    assert data["assignment"] == plan.assignment and data["d_plan"] == sc.landing.safety_distance + 20.0
    np.testing.assert_array_equal(data["cost_matrix"], plan.cost_matrix)
    for tr, t in zip(data["trajectories"], plan.final):
        np.testing.assert_allclose(tr["x"][-1], t.state(t.t_final)[0][0], atol=1e-9)


@pytest.mark.slow
def test_escalation_takes_the_paper_plan_out_of_d_s(sc):
    """The paper's plan before any replanning has a pair within d_s: escalation (joint
    solves of the clusters with the others frozen, re-allocation of a cluster's points)
    leaves no pair within d_s on a finer clock than the one it checks on; every step is
    recorded and emitted, a joint step that is adopted leaves the frozen plans as they
    were, and a re-allocation permutes the cluster's own points."""
    ids = list(range(sc.n))
    x = sc.initial_states()
    rp = ReplanSettings(d_s=sc.landing.safety_distance)
    with InProcessTransport(_specs(sc, ids)) as tp:
        co = Coordinator(tp, sc.landing.points_array(), rp, EventLog())
        plan = co.initial_plan(0.0, {i: x[i] for i in ids}, replanning=False)
        assert plan.conflicts_after.min_separation_m < rp.d_s
        assignment0 = list(co.assignment)
        snapshots = []
        original = co.initial._joint

        def joint(cluster, agents, t, closest):
            before = {a: co.trajs[a] for a in agents}
            info = original(cluster, agents, t, closest)
            snapshots.append((cluster, before, {a: co.trajs[a] for a in agents}))
            return info

        co.initial._joint = joint
        steps = co.initial.escalate(ids, 0.0, {i: x[i] for i in ids}, plan.cost_matrix)
    assert steps and all(st["step"] in ("joint", "prioritized", "reallocation", "vertical") for st in steps)
    assert any(st["adopted"] for st in steps)
    after = detect_conflicts([co.trajs[a] for a in ids], rp.d_s, 0.02)
    assert after.min_separation_m >= rp.d_s
    joints = [st for st in steps if st["step"] == "joint"]
    assert len(joints) == len(snapshots)
    for st, (cluster, before, after_joint) in zip(joints, snapshots):
        for a in set(ids) - set(cluster):  # the others are frozen
            assert after_joint[a] is before[a]
        if st["adopted"]:
            assert st["closest_after_m"] > st["closest_before_m"]
            assert all(after_joint[a] is not before[a] for a in cluster)
    for st in steps:
        if st["step"] == "reallocation" and st["adopted"]:
            members = [a - 1 for a in st["cluster"]]
            assert sorted(co.assignment[a] for a in members) == sorted(assignment0[a] for a in members)
    assert sum(e["type"] == "escalation" for e in co.events.events) == len(steps)


def test_replan_settings_escalation_fields_are_checked():
    with pytest.raises(ValueError, match="joint_max_size"):
        ReplanSettings(joint_max_size=1)
    with pytest.raises(ValueError, match="joint_max_time_s"):
        ReplanSettings(joint_max_time_s=0.0)


def test_the_coordinator_is_built_complete_from_its_pieces():
    """The constructor builds every piece over one plan book; the pieces' state reads
    through the coordinator and cannot be set on it from outside."""
    co = Coordinator(None, [(0.0, 0.0), (30.0, 0.0)], ReplanSettings(d_s=20.0), EventLog(), trim_brake=0.3)
    assert co.trim_brake == co.initial.trim_brake == 0.3 and co.points.shape == (2, 2)
    assert co.plans is co.initial.plans is co.separation.plans is co.declarations.plans
    for name in ("trim_brake", "assignment", "trajs", "noncooperative", "points"):
        with pytest.raises(AttributeError):
            setattr(co, name, None)
    assert Coordinator(None, [(0.0, 0.0)], ReplanSettings(d_s=20.0), EventLog()).trim_brake is None
