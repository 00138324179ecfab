"""What one guidance re-plan (eq. 11) costs in IPOPT, and what its start and options buy.

Run: python bench/landing_solve.py [--scenario paper] [--seed 2] [--repeat 3]

Flies one seed, records every guidance re-plan's problem and primal start (the shifted
previous plan) as the agents pose them, then solves them all again, one after another,
in this process under each of: the guidance's own options (a primal start, IPOPT's
default barrier); a primal-dual start from the same vehicle's previous re-plan with
IPOPT's warm-start options at several initial barriers and bound pushes; and the NLP
compiled to C (CasADi ``jit``). Prints per configuration the total and median solve
time, IPOPT's iterations, the time per iteration and the share of it spent evaluating
the NLP's functions, and the largest relative change of the optimal objective against
the guidance's own solve (medians over ``--repeat``).
"""

from __future__ import annotations

import argparse
import statistics
import time

import casadi as ca
import numpy as np

from paraswarm.loop.coordinated import fly
from paraswarm.planning import landing as _landing
from paraswarm.planning.solve import ipopt_options
from paraswarm.scenario import load_scenario


def record(scenario: str, seed: int) -> tuple[_landing.LandingOCP, list[dict]]:
    """The guidance re-plans of one flight: each problem, its heading branch, its primal
    start and the multipliers of the same vehicle's previous re-plan."""
    cases, last = [], {}
    solve = _landing.LandingOCP.solve
    ocps = []

    def recording(self, problem, warm=None, psi_target=None, frozen=None, d_s=None, soft_m=0.0):
        sol = solve(self, problem, warm, psi_target, frozen, d_s, soft_m)
        if not self.n_obstacles and isinstance(warm, np.ndarray):  # the shifted plan: a re-plan
            key = tuple(np.round(problem.target, 6))
            if key in last:
                cases.append({"problem": problem, "psi": sol.psi_target, "x0": warm, "duals": last[key]})
            last[key] = (sol.lam_w, sol.lam_g)
            ocps.append(self)
        return sol

    _landing.LandingOCP.solve = recording
    try:
        sc = load_scenario(scenario)
        fly(sc, seed, sc.settings)
    finally:
        _landing.LandingOCP.solve = solve
    return ocps[0], cases


def solve_all(ocp, cases, opts: dict, duals: bool) -> dict:
    solver = ca.nlpsol("bench", "ipopt", ocp.nlp, opts)
    lbg, ubg = ocp.constraint_bounds()
    times, iters, fevals, objectives = [], [], [], []
    for c in cases:
        pr, psi = c["problem"], c["psi"]
        lbw, ubw = ocp.bounds(pr)
        args = dict(x0=ocp.fit(c["x0"], pr, psi), p=ocp.parameters(pr, psi), lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        if duals:
            args.update(lam_x0=c["duals"][0], lam_g0=c["duals"][1])
        t0 = time.perf_counter()
        out = solver(**args)
        times.append(time.perf_counter() - t0)
        st = solver.stats()
        iters.append(int(st["iter_count"]))
        fevals.append(sum(v for k, v in st.items() if k.startswith("t_wall_nlp")))
        objectives.append(float(out["f"]))
    return {"times": np.array(times), "iters": np.array(iters), "fevals": float(np.sum(fevals)),
            "f": np.array(objectives)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    ocp, cases = record(args.scenario, args.seed)
    s = ocp.settings
    print(f"{args.scenario}, seed {args.seed}: {len(cases)} guidance re-plans (eq. 11: {ocp.n_w} variables, "
          f"{ocp.n_g} constraints), re-solved {args.repeat} times each way")
    base = ipopt_options(s, avoidance=False, warm=False)
    configs = [("guidance's options (primal start)", base, False)]
    for mu, push in ((1e-6, 1e-9), (1e-4, 1e-3), (1e-2, 1e-3)):
        o = ipopt_options(s, avoidance=False, warm=True)
        o.update({"ipopt.mu_init": mu, "ipopt.warm_start_bound_push": push, "ipopt.warm_start_slack_bound_push": push,
                  "ipopt.warm_start_mult_bound_push": push})
        configs.append((f"primal-dual start, mu_init {mu:g}, push {push:g}", o, True))
    configs.append(("NLP compiled to C (jit)", {**base, "jit": True, "compiler": "shell",
                                                  "jit_options": {"flags": ["-O2"]}}, False))
    print(f"{'configuration':<46} {'total s':>8} {'median ms':>9} {'iters med':>9} {'mean':>5} {'ms/iter':>7} "
          f"{'f evals':>7} {'max |df|/f':>10}")
    reference = None
    for label, opts, duals in configs:
        try:
            runs = [solve_all(ocp, cases, opts, duals) for _ in range(args.repeat)]
        except RuntimeError as exc:  # no C compiler for jit
            print(f"{label:<46} not run: {str(exc).splitlines()[0]}")
            continue
        total = statistics.median(r["times"].sum() for r in runs)
        med = statistics.median(float(np.median(r["times"])) for r in runs)
        it = runs[0]["iters"]
        share = statistics.median(r["fevals"] / r["times"].sum() for r in runs)
        if reference is None:
            reference = runs[0]["f"]
        df = float(np.max(np.abs(runs[0]["f"] - reference) / np.maximum(1.0, np.abs(reference))))
        print(f"{label:<46} {total:>8.2f} {1e3 * med:>9.1f} {np.median(it):>9.0f} {it.mean():>5.1f} "
              f"{1e3 * total / it.sum():>7.2f} {100 * share:>6.0f}% {df:>10.1e}", flush=True)


if __name__ == "__main__":
    main()
