"""Landing planning (eq. 11-21) against independent truth: exact re-integration,
re-solves, brute-force assignment, the paper's Table 2."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from paraswarm import allocate
from paraswarm.models import KinematicModel
from paraswarm.planning.allocation import AllocationError, assignment_cost
from paraswarm.planning.collocation import radau_basis
from paraswarm.planning.landing import LandingOCP, LandingProblem, LandingSettings
from paraswarm.planning.plan import solve_assigned
from paraswarm.planning.pricing import price_points
from paraswarm.scenario import load_scenario

#: ``paraswarm plan`` options of the paper's planning comparison: no planning buffer over d_s.
PAPER_PLANNING = ("--set", "replan.buffer_m=0", "--set", "replan.request_margin_m=0")

TABLE2 = np.array([
    [11.70, 12.74, 12.66, 11.55, 10.52, 10.59],
    [11.47, 12.59, 12.54, 11.36, 10.24, 10.29],
    [12.52, 13.62, 13.53, 12.34, 11.24, 11.33],
    [9.78, 10.61, 10.67, 9.91, 9.08, 9.02],
    [10.95, 12.22, 12.56, 11.63, 10.35, 10.02],
    [11.73, 12.65, 12.68, 11.81, 10.89, 10.86],
])
TABLE2_MARKED = [3, 5, 4, 1, 0, 2]  # LP 4, 6, 5, 2, 1, 3 (0-based)


@pytest.fixture(scope="module")
def km():
    return KinematicModel.from_trim(None, 3.0, 0.25)  # the paper scenario's trim_brake


@pytest.fixture(scope="module")
def ocp():
    return LandingOCP()


@pytest.fixture(scope="module")
def paper_refs(ocp, km):
    sc = load_scenario("paper")
    out = []
    for x in sc.initial_states():
        pr = LandingProblem(x0=(x[0], x[1], x[2], x[5]), model=km, target=(0.0, 0.0))
        out.append(ocp.solve_best_branch(pr))
    return out


# ------------------------------------------------------------------- collocation
@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_radau_basis_integrates_and_differentiates_polynomials_exactly(d):
    b = radau_basis(d)
    assert b.tau[-1] == pytest.approx(1.0)
    for p in range(d + 1):  # degree-d polynomials are represented exactly
        vals = b.tau**p
        np.testing.assert_allclose(vals @ b.C, p * b.tau ** max(p - 1, 0) * (p > 0), atol=1e-10)
        assert vals @ b.D == pytest.approx(1.0)
        assert b.B @ vals == pytest.approx(1.0 / (p + 1))


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_radau_weights_are_the_lagrange_basis(d):
    b = radau_basis(d)
    np.testing.assert_allclose(b.weights(b.tau), np.eye(d + 1), atol=1e-12)  # l_r(tau_j) = delta_rj
    s = np.linspace(-0.2, 1.3, 17)  # also outside [0, 1]: the polynomial itself
    for p in range(d + 1):
        np.testing.assert_allclose(b.interpolate((b.tau**p)[:, None], s)[:, 0], s**p, atol=1e-11)


# ------------------------------------------------------------------- landing OCP
def test_solutions_reach_the_centre_and_reintegrate_exactly(paper_refs, km):
    """Re-integrating eq. 10 in closed form with the optimal piecewise-constant control
    reproduces the collocation states to well within a metre."""
    for sol in paper_refs:
        assert sol.success and sol.reachable, sol.status
        tr = sol.trajectory
        x = np.array(sol.problem.x0, dtype=float)
        bps = tr.breakpoints
        worst = 0.0
        for k in range(tr.elements):
            x = km.propagate(x, tr.controls[k], bps[k + 1] - bps[k])
            worst = max(worst, np.max(np.abs(x[:3] - tr.state(bps[k + 1])[0, :3])))
        assert worst < 1.0
        end = tr.state(tr.t_final)[0]
        assert np.hypot(end[0], end[1]) < 0.5 and abs(end[2]) < 0.5
        assert abs(end[3] - sol.psi_target) < math.radians(0.5)
        assert np.all(np.abs(tr.controls) <= km.psi_dot_max + 1e-9)


def test_beta_dominates_the_terminal_multipliers(paper_refs, km):
    for sol in paper_refs:
        assert sol.beta_ok and np.max(np.abs(sol.terminal_multipliers)) < 10.0
    # A penalty weight below the multipliers trades the landing point away, and says so.
    weak = LandingOCP(LandingSettings(beta=1e-5)).solve(paper_refs[0].problem, psi_target=paper_refs[0].psi_target)
    assert not weak.beta_ok and not weak.reachable


def test_warm_start_converges_at_once(ocp, paper_refs):
    sol = paper_refs[3]
    again = ocp.solve(sol.problem, warm=sol)
    assert again.success and again.iterations <= 3
    assert again.control_energy == pytest.approx(sol.control_energy, rel=1e-6)


def test_unreachable_point_returns_the_miss(ocp, km):
    """Too far to glide: a converged solution still comes back, with the slack showing
    the miss, and is no success."""
    pr = LandingProblem(x0=(0.0, -800.0, 300.0, 0.0), model=km, target=(0.0, 2000.0))
    sol = ocp.solve(pr)
    assert sol.converged and not sol.success and sol.status == "Terminal_Miss"
    assert not sol.reachable and not sol.beta_ok  # the penalty saturates
    assert np.hypot(*sol.terminal_miss[:2]) > 500.0  # 2.8 km away, about 0.6 km of glide


def test_trajectory_sampling_includes_every_control_switch(paper_refs):
    tr = paper_refs[0].trajectory
    s = tr.sample(1.0)
    t = np.array(s["t"])
    assert np.all(np.diff(t) <= 1.0 + 1e-9) and t[0] == tr.t0 and t[-1] == pytest.approx(tr.t_final)
    for b in tr.breakpoints:
        assert np.min(np.abs(t - b)) < 1e-9
    # u_psi[k] is the control on [t[k], t[k+1]).
    mid = 0.5 * (t[:-1] + t[1:])
    np.testing.assert_allclose(np.array(s["u_psi"])[:-1], tr.control(mid))


# ---------------------------------------------------------------------- pricing
@pytest.mark.parametrize("radius, tol1, tol2", [(100.0, 0.02, 0.01), (250.0, 0.10, 0.03)])
def test_sensitivity_prices_match_resolves(ocp, km, paper_refs, radius, tol1, tol2):
    ang = np.linspace(0, 2 * np.pi, 6, endpoint=False) + 0.3
    pts = np.c_[radius * np.cos(ang), radius * np.sin(ang)]
    for ref in paper_refs[::2]:
        pp = price_points(ocp, ref, pts)
        resolved = np.array([
            ocp.solve(LandingProblem(x0=ref.problem.x0, model=km, target=tuple(p)), warm=ref).control_energy
            for p in pts
        ])
        assert np.max(np.abs(pp.first_order / resolved - 1)) < tol1
        assert np.max(np.abs(pp.second_order / resolved - 1)) < tol2


def test_prediction_is_a_better_warm_start(ocp, km, paper_refs):
    ref = paper_refs[4]
    pts = np.array([[100.0, 0.0]])
    pp = price_points(ocp, ref, pts)
    pr = LandingProblem(x0=ref.problem.x0, model=km, target=(100.0, 0.0))
    from_pred = ocp.solve(pr, warm=pp.predicted_primal(0), psi_target=ref.psi_target)
    cold = ocp.solve(pr, psi_target=ref.psi_target)
    assert from_pred.success
    assert from_pred.control_energy == pytest.approx(cold.control_energy, rel=1e-5)
    assert from_pred.iterations <= cold.iterations


def test_a_converged_solve_that_misses_is_a_failure_and_the_other_branches_are_tried(ocp, km, paper_refs):
    """Parafoil 1 to (100, 0) on the heading branch nearest its start: IPOPT converges
    to a plan that arrives 162 m up and 1.7 rad off (the l1 penalty makes a miss
    feasible); that is no success, and the neighbouring branch meets every terminal
    condition, as the three-branch solve finds."""
    sc = load_scenario("paper")
    x = sc.initial_states()[0]
    pr = LandingProblem(x0=(x[0], x[1], x[2], x[5]), model=km, target=(100.0, 0.0))
    near = ocp.solve(pr, psi_target=pr.branch_target())
    assert near.converged and not near.success and near.status == "Terminal_Miss"
    assert abs(near.terminal_miss[2]) > 100.0
    best = ocp.solve_branches(pr, near)
    assert best.success and best.converged and best.status == "Solve_Succeeded" and best.reachable
    assert best.psi_target != near.psi_target
    assert best.objective == pytest.approx(ocp.solve_best_branch(pr).objective, rel=1e-6)
    assert best.objective < 1e-2 * near.objective
    # the assigned solve (eq. 21) from parafoil 1's reference lands on the same plan
    ref = paper_refs[0]
    pp = price_points(ocp, ref, [(100.0, 0.0)])
    assigned = solve_assigned(ocp, pr, ref, pp, 0)
    assert assigned.success and assigned.objective == pytest.approx(best.objective, rel=1e-6)


@pytest.mark.parametrize("tol_m, ok", [(200.0, True), (5.0, False)])
def test_the_terminal_tolerance_decides_success(km, tol_m, ok):
    """The same converged miss is a success only under a tolerance wider than it."""
    sc = load_scenario("paper")
    x = sc.initial_states()[0]
    pr = LandingProblem(x0=(x[0], x[1], x[2], x[5]), model=km, target=(100.0, 0.0))
    loose = LandingOCP(LandingSettings(terminal_tolerance_m=tol_m, terminal_tolerance_deg=180.0))
    sol = loose.solve(pr, psi_target=pr.branch_target())
    assert sol.converged and sol.success is ok


# -------------------------------------------------------------------- allocation
def test_paper_table2_assignment():
    a = allocate(TABLE2)
    assert a == TABLE2_MARKED
    assert assignment_cost(TABLE2, a) == pytest.approx(67.32, abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("shape", [(5, 5), (4, 6)])
def test_allocation_matches_brute_force(seed, shape):
    R = np.random.default_rng(seed).uniform(0, 10, shape)
    a = allocate(R)
    assert len(set(a)) == shape[0]
    best = min(sum(R[i, k] for i, k in enumerate(p)) for p in itertools.permutations(range(shape[1]), shape[0]))
    assert assignment_cost(R, a) == pytest.approx(best)


@pytest.mark.parametrize("R, msg", [
    (np.ones((3, 2)), "only 2 landing points"),
    (np.array([[1.0, np.nan], [2.0, 3.0]]), "finite"),
    (np.array([[1.0, np.inf], [2.0, 3.0]]), "finite"),
    (np.ones(3), "2-D"),
])
def test_allocation_rejects_bad_matrices(R, msg):
    with pytest.raises(AllocationError, match=msg):
        allocate(R)


@pytest.mark.parametrize("method", ["kkt", "casadi"])
def test_sensitivity_solves_the_kkt_system_of_eq_16(ocp, paper_refs, method):
    """Independent check of eq. 16-17: assemble the KKT matrix at the solution (active
    bounds fixed) from the MX graph, solve M ds = -N_theta by sparse LU, and compare
    with both sensitivity paths (the banded structured solve and CasADi's forward
    derivative)."""
    import casadi as ca
    import scipy.sparse as sps
    import scipy.sparse.linalg as spl

    ref = paper_refs[1]
    nlp = ocp.nlp
    lam = ca.MX.sym("lam", nlp["g"].numel())
    L = nlp["f"] + ca.dot(lam, nlp["g"])
    H = ca.Function("H", [nlp["x"], nlp["p"], lam], [ca.hessian(L, nlp["x"])[0]])
    J = ca.Function("J", [nlp["x"], nlp["p"]], [ca.jacobian(nlp["g"], nlp["x"])])
    G = ca.Function("G", [nlp["x"], nlp["p"]], [ca.jacobian(nlp["g"], nlp["p"])[:, ocp.p_layout.slice("theta")]])
    P = ref.problem.parameters(ref.psi_target)
    Hm, Jm, Gm = H(ref.w, P, ref.lam_g).sparse(), J(ref.w, P).sparse(), np.asarray(G(ref.w, P))
    free = np.flatnonzero(np.abs(ref.lam_w) < 1e-6)
    K = sps.bmat([[Hm[free][:, free], Jm[:, free].T], [Jm[:, free], None]], format="csc")
    sol = spl.splu(K).solve(np.vstack([np.zeros((free.size, 2)), -Gm]))
    dw = np.zeros((ocp.n_w, 2))
    dw[free] = sol[: free.size]
    pp = price_points(ocp, ref, [[50.0, 50.0]], method=method)
    np.testing.assert_allclose(dw, pp.dw_dtheta, atol=1e-7)
    # Envelope theorem: the value gradient is the multiplier term lam' dg/dtheta.
    np.testing.assert_allclose(Gm.T @ ref.lam_g, pp.gradient, rtol=1e-5, atol=1e-9)


def test_plan_command_writes_a_consistent_plan(tmp_path):
    import json

    from click.testing import CliRunner

    from paraswarm.cli import main

    res = CliRunner().invoke(main, ["plan", "paper", "--out", str(tmp_path), "--verify-sensitivity",
                                    *PAPER_PLANNING])
    assert res.exit_code == 0, res.output + res.stderr
    plan = json.loads((tmp_path / "plan.json").read_text())
    for key in ("landing_points", "cost_matrix", "cost_matrix_resolved", "assignment", "kinematic", "trajectories",
                "timing_s", "solves"):
        assert key in plan
    R = np.array(plan["cost_matrix"])
    Rr = np.array(plan["cost_matrix_resolved"])
    assert R.shape == (6, 6) and np.max(np.abs(R / Rr - 1)) < 0.01
    assert sorted(plan["assignment"]) == list(range(6))
    assert plan["assignment"] == allocate(R)
    for key in ("pricing", "resolve_total", "allocation", "trajectories_wall"):
        assert plan["timing_s"][key] >= 0
    assert all(s["success"] for s in plan["solves"])
    # Integrating eq. 10 with the sampled controls (u_psi[k] on [t_k, t_k+1)) reproduces the states.
    for tr, kin in zip(plan["trajectories"], plan["kinematic"]):
        km = KinematicModel(v_h=kin["v_h"], v_d=kin["v_d"], psi_dot_max=kin["psi_dot_max"], w_x=kin["w_x"])
        t = np.array(tr["t"])
        X = np.c_[tr["x"], tr["y"], tr["h"], tr["psi"]]
        assert np.all(np.diff(t) <= 1.0 + 1e-9)
        x = X[0]
        for k in range(len(t) - 1):
            x = km.propagate(x, tr["u_psi"][k], t[k + 1] - t[k])
            assert np.max(np.abs(x[:3] - X[k + 1, :3])) < 1.0
        lp = plan["landing_points"][tr["landing_point"]]
        assert np.hypot(X[-1, 0] - lp[0], X[-1, 1] - lp[1]) < 1.0 and tr["reachable"]
    assert (tmp_path / "plan_3d.png").exists()
    assert "[" in res.output  # the Table 2-style matrix with the assignment marked


def test_failed_solves_are_reported_and_the_plan_carries_on():
    """An IPOPT failure (iteration limit) is recorded per solve with its status, and as a
    solver-failure event; no exception, a finite cost matrix, every point assigned."""
    import dataclasses

    from paraswarm.loop.coordinated import plan_initial
    from paraswarm.report.plan import plan_data

    paper = load_scenario("paper")
    sc = dataclasses.replace(paper, parafoils=paper.parafoils[:3],
                             landing=dataclasses.replace(paper.landing, points=paper.landing.points[:3]))
    tree = sc.settings.replace(landing={"max_iter": 2})
    plan, events = plan_initial(sc, tree)
    assert len(plan.final_solutions) == 3 and sorted(plan.assignment) == [0, 1, 2]
    solves = plan_data(plan, sc, tree)["solves"]
    failed = [s for s in solves if not s["success"]]
    assert failed and all(s["status"] == "Maximum_Iterations_Exceeded" for s in failed)
    assert {s["kind"] for s in solves} == {"reference", "final"}
    assert {e["solve"] for e in events if e["type"] == "solver_failure"} >= {"reference"}
    assert np.all(np.isfinite(plan.cost_matrix))


def test_pricing_falls_back_to_casadi_when_the_kkt_solve_is_singular(ocp, paper_refs, monkeypatch):
    from paraswarm.planning import sensitivity

    ref = paper_refs[2]
    pts = [[80.0, -40.0], [-60.0, 30.0]]
    expected = price_points(ocp, ref, pts, method="casadi")

    def singular(*args, **kwargs):
        raise sensitivity.SensitivityError("singular")

    monkeypatch.setattr(ocp.kkt_sensitivity, "solve", singular)
    got = price_points(ocp, ref, pts)
    np.testing.assert_allclose(got.second_order, expected.second_order, rtol=1e-9)
    with pytest.raises(ValueError, match="method must be"):
        price_points(ocp, ref, pts, method="exact")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_heading_reachable_is_the_turn_made_while_sinking(km, sign):
    """Eq. 10 sinks at v_d + lambda_d and turns at most psi_dot_max: the closed-form bound on
    the heading change by the landing altitude, either way round."""
    pr = LandingProblem(x0=(0.0, 0.0, 120.0, 0.3), model=km, target=(100.0, 0.0))
    turn = km.psi_dot_max * 120.0 / (km.v_d + km.lambda_d)
    assert pr.heading_reachable(0.3 + sign * (turn - 1e-6))
    assert not pr.heading_reachable(0.3 + sign * (turn + 1e-6))


@pytest.mark.parametrize("prune", [True, False])
def test_branches_a_vehicle_cannot_turn_to_are_not_solved(ocp, km, prune):
    """Low over the ground a neighbouring branch (a full turn more) cannot be flown before
    the landing altitude: solve_branches does not solve it (``landing.prune_branches``;
    without it both neighbours are solved); high up it can be flown."""
    calls = []

    class Counting:
        settings = dataclasses.replace(ocp.settings, prune_branches=prune)

        def __getattr__(self, name):
            return getattr(ocp, name)

        def solve(self, problem, **kw):
            calls.append(kw.get("psi_target"))
            return ocp.solve(problem, **kw)

    low = LandingProblem(x0=(0.0, 0.0, 60.0, 0.0), model=km, target=(150.0, 60.0), psi_f=math.pi / 2)
    first = ocp.solve(low)
    assert not first.success  # 60 m up, 160 m away and a quarter turn: the glide's heading misses
    assert not low.heading_reachable(first.psi_target + 2 * math.pi)
    assert not low.heading_reachable(first.psi_target - 2 * math.pi)
    best = LandingOCP.solve_branches(Counting(), low, first)
    if prune:
        assert best is first and calls == []
    else:
        assert sorted(calls) == pytest.approx([first.psi_target - 2 * math.pi, first.psi_target + 2 * math.pi])
        assert not best.success
    high = LandingProblem(x0=(0.0, 0.0, 1500.0, 0.0), model=km, target=(150.0, 60.0), psi_f=math.pi / 2)
    assert high.heading_reachable(first.psi_target + 2 * math.pi)


@pytest.mark.parametrize("ahead_m,short", [(700.0, True), (560.0, False)])
def test_short_of_range_marks_a_point_beyond_the_glide(ocp, km, ahead_m, short):
    """300 m up the glide carries the vehicle some 557 m (downwind): a point 700 m ahead is
    met across at an altitude below the ground (short of range); one 560 m ahead is a success."""
    pr = LandingProblem(x0=(0.0, 0.0, 300.0, 0.0), model=km, target=(ahead_m, 0.0), psi_f=0.0)
    sol = ocp.solve(pr)
    tol = ocp.settings.terminal_tolerance_m
    assert sol.converged and sol.success is not short
    assert sol.short_of_range(tol) is short
    if short:
        assert np.hypot(*sol.terminal_miss[:2]) <= tol and sol.terminal_miss[2] < -tol
