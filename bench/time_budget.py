"""Where a closed-loop run's wall time goes, per seed (the real-time factor's budget).

Run: python bench/time_budget.py [--seeds 10] [--first 1] [--scenario paper] [--set SECTION.FIELD=VALUE ...]
     python bench/time_budget.py --sizes 6,24,100 [--fly-seconds 60] [--layout stick] [--seed 3]

Flies each seed once in this process (after one warm-up flight, so that the one-time
builds and C compilation are not counted) and prints, from the agents' own records:
the wall time, the flight time and the real-time factor; the eq. 25 sub-problems
(count, total and mean solve time) and the proximity-triggered rounds that caused
many of them; the guidance re-plans (eq. 11), the NMPC solves (eq. 31) and the
corrections (eq. 26), each as count and total seconds; and the rest (truth simulator,
detection, coordination, bookkeeping) as wall time minus those.

With ``--sizes``, the same budget by number of parafoils: for each N a generated drop
(``bench/scale.py``'s: ``scenario generate --n N --layout L --seed S``) is planned and
flown for ``--fly-seconds`` of simulated time in one process (``run.jobs = 1``: every
second counted is one core's), after a warm-up flight of the paper scenario. Prints the
plan at t0 and its stages (s), then for the loop each stage's cost per vehicle per second
of flight (core-milliseconds per vehicle-second: flat in N is linear scaling), the truth
simulator timed on its own, the NMPC solve's median and maximum (ms), and the loop's
real-time factor; and under each size how eq. 25's in-flight re-solves split between the
half-space form and its ball-form retries.
"""

from __future__ import annotations

import argparse
import statistics
import time

from paraswarm.loop.coordinated import fly
from paraswarm.scenario import load_scenario
from paraswarm.sim import simulator as _simulator

from settings_args import add_set_argument, settings_from_args


class _Timed:
    """Wall time spent in one method, summed (the truth simulator's step)."""

    def __init__(self, owner, name: str):
        self.total = 0.0
        inner = getattr(owner, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return inner(*a, **k)
            finally:
                self.total += time.perf_counter() - t0

        setattr(owner, name, timed)


class _Eq25Forms:
    """Eq. 25's in-flight re-solves by form: the half-space solves, and the ball-form
    retries (:meth:`AvoidanceSolver.solve <paraswarm.planning.replanning.AvoidanceSolver.solve>`)
    with how many were adopted, their time and IPOPT's verdicts."""

    def __init__(self):
        from paraswarm.planning import replanning
        from paraswarm.planning.landing import LandingOCP

        self.rows = []
        self.on = False
        inner, ocp_solve = replanning.AvoidanceSolver.solve, LandingOCP.solve
        book = self

        def solve(solver, prev, frozen, d_s, soft_m=0.0):
            calls = []

            def recording(ocp, *a, **k):
                t0 = time.perf_counter()
                sol = ocp_solve(ocp, *a, **k)
                calls.append((ocp.settings.avoidance_form, time.perf_counter() - t0, sol))
                return sol

            LandingOCP.solve = recording
            try:
                out = inner(solver, prev, frozen, d_s, soft_m)
            finally:
                LandingOCP.solve = ocp_solve
            if book.on:
                book.rows.append((calls, out[0]))
            return out

        replanning.AvoidanceSolver.solve = solve

    def line(self) -> str:
        half = [(dt, s) for calls, _ in self.rows for form, dt, s in calls[:1]]
        ball = [(dt, s, out) for calls, out in self.rows for form, dt, s in calls[1:2] if form == "ball"]
        adopted = sum(1 for _, s, out in ball if s is out)
        maxed = sum(1 for _, s, _ in ball if s.status == "Maximum_Iterations_Exceeded")
        return (f"      eq. 25 in flight: {len(self.rows)} re-plans; half-space {sum(d for d, _ in half):.1f} s; "
                f"ball-form retries {len(ball)} ({adopted} adopted, {maxed} at the iteration limit) "
                f"{sum(d for d, _, _ in ball):.1f} s")


def by_size(args) -> None:
    """The budget by number of parafoils (``--sizes``)."""
    from scale import _scenario

    sim = _Timed(_simulator.TruthSimulator, "advance")
    forms = _Eq25Forms()
    warm = load_scenario("paper")
    fly(warm, 1, warm.settings)
    print(f"generated drops, layout {args.layout}, seed {args.seed}; plan, then {args.fly_seconds:g} s of the loop in "
          "one process (run.jobs = 1);\n"
          "plan columns in s, the loop's stages in core-ms per vehicle-second")
    print(f"{'N':>4} {'plan s':>7} {'rows':>5} {'traj':>5} {'repl':>5} {'esc':>5} | "
          f"{'eq11':>5} {'eq25':>5} {'nmpc':>5} {'corr':>5} {'sim':>5} {'rest':>5} {'total':>6} | "
          f"{'nmpc med':>8} {'max ms':>6} | {'RTF':>5}")
    for n in (int(v) for v in args.sizes.split(",")):
        sc = _scenario(n, args.seed, args.layout)
        tree = settings_from_args(args, sc.settings).with_assignments(
            ["run.jobs=1", "run.verify_pricing=false", "run.compare_centralized=false"])
        marks = {}

        forms.rows, forms.on = [], False

        def progress(t, airborne, info, marks=marks):
            if "t0" not in marks:
                marks.update(t0=t, wall0=time.perf_counter(), sim0=sim.total)
                forms.on = True
            marks.update(t=t, wall=time.perf_counter(), sim=sim.total)
            if t >= args.fly_seconds:
                raise KeyboardInterrupt

        t_start = time.perf_counter()
        r = fly(sc, sc.seed, tree, progress=progress)
        plan_s = marks["wall0"] - t_start
        flown = marks["t"] - marks["t0"]
        wall = marks["wall"] - marks["wall0"]
        t0 = marks["t0"]
        reps = r.reports

        def after(times, stamps):
            return sum(x for x, ts in zip(times, stamps) if ts >= t0)

        eq11 = sum(after(a.guidance_times_s, a.guidance_t) for a in reps)
        eq25 = sum(after(a.replan_times_s, a.replan_t) for a in reps)
        nm = [x for a in reps for x, ts in zip(a.nmpc_times_s, a.nmpc_t) if ts >= t0]
        corr = sum(after(a.correction_times_s, a.correction_t) for a in reps)
        sim_s = marks["sim"] - marks["sim0"]
        rest = wall - eq11 - eq25 - sum(nm) - corr - sim_s
        per = 1e3 / (n * flown)
        st = r.plan.timing_s if r.plan is not None else {}
        print(f"{n:>4} {plan_s:>7.2f} {st.get('cost_rows_wall', 0):>5.1f} {st.get('trajectories_wall', 0):>5.1f} "
              f"{st.get('replanning', 0):>5.1f} {st.get('escalation', 0):>5.1f} | "
              f"{eq11 * per:>5.1f} {eq25 * per:>5.1f} {sum(nm) * per:>5.1f} {corr * per:>5.1f} {sim_s * per:>5.1f} "
              f"{rest * per:>5.1f} {wall * per:>6.1f} | {1e3 * statistics.median(nm):>8.2f} {1e3 * max(nm):>6.1f} | "
              f"{flown / wall:>5.2f}", flush=True)
        print(forms.line(), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--sizes", help="comma-separated numbers of parafoils: the budget by size (generated drops)")
    ap.add_argument("--fly-seconds", type=float, default=60.0, help="with --sizes: simulated seconds flown")
    ap.add_argument("--layout", default="stick", help="with --sizes: the generated drops' release layout")
    ap.add_argument("--seed", type=int, default=3, help="with --sizes: the generated drops' seed")
    add_set_argument(ap)
    args = ap.parse_args()
    if args.sizes:
        by_size(args)
        return
    sc = load_scenario(args.scenario)
    settings = settings_from_args(args, sc.settings)
    t0 = time.perf_counter()
    fly(sc, args.first, settings)  # warm-up: builds and compilation
    print(f"{sc.name}: warm-up flight {time.perf_counter() - t0:.1f} s (builds, compilation)")
    print(f"{'seed':>4} {'wall s':>7} {'flight s':>8} {'RTF':>5} | {'eq25 n':>6} {'eq25 s':>6} {'ms/solve':>8} "
          f"{'prox':>4} | {'eq11 n':>6} {'eq11 s':>6} | {'nmpc n':>6} {'nmpc s':>6} | {'corr s':>6} | "
          f"{'rest s':>6}")
    for seed in range(args.first, args.first + args.seeds):
        r = fly(sc, seed, settings)
        flight = float(max(r.sim.touchdown_time))
        reps = r.reports
        rep_t = [x for a in reps for x in a.replan_times_s]
        gui_t = [x for a in reps for x in a.guidance_times_s]
        nm_t = [x for a in reps for x in a.nmpc_times_s]
        co_t = [x for a in reps for x in a.correction_times_s]
        prox = sum(1 for e in r.events if e.get("type") == "proximity")
        solved = sum(rep_t) + sum(gui_t) + sum(nm_t) + sum(co_t)
        print(f"{seed:4d} {r.wall_time_s:7.2f} {flight:8.1f} {flight / r.wall_time_s:5.1f} | {len(rep_t):6d} "
              f"{sum(rep_t):6.2f} {1e3 * sum(rep_t) / max(len(rep_t), 1):8.1f} {prox:4d} | {len(gui_t):6d} "
              f"{sum(gui_t):6.2f} | {len(nm_t):6d} {sum(nm_t):6.2f} | {sum(co_t):6.3f} | "
              f"{r.wall_time_s - solved:6.2f}", flush=True)


if __name__ == "__main__":
    main()
