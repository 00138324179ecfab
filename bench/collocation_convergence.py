"""Convergence of the landing OCP's control energy with the collocation mesh.

Run: python bench/collocation_convergence.py
For each paper parafoil, R to the area centre for several (elements, degree) against a
fine reference (80 elements, degree 5); prints the worst relative difference and the
solve time, the basis for the default mesh.
"""

from __future__ import annotations

import numpy as np

from paraswarm.models import KinematicModel
from paraswarm.planning.landing import LandingOCP, LandingProblem, LandingSettings
from paraswarm.scenario import load_scenario


def main() -> None:
    sc = load_scenario("paper")
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    starts = sc.initial_states()[:, [0, 1, 2, 5]]
    fine = LandingOCP(LandingSettings(elements=80, degree=5))
    refs = [fine.solve_best_branch(LandingProblem(x0=tuple(x), model=km, target=(0.0, 0.0))) for x in starts]
    print(f"reference: 80 elements, degree 5; R = {[round(r.control_energy, 5) for r in refs]}")
    print(f"{'elements':>8} {'degree':>6} {'max |dR|/R':>12} {'median solve ms':>16}")
    for K in (5, 10, 20, 40):
        for d in (1, 2, 3):
            ocp = LandingOCP(LandingSettings(elements=K, degree=d))
            errs, times = [], []
            for x, ref in zip(starts, refs):
                s = ocp.solve(LandingProblem(x0=tuple(x), model=km, target=(0.0, 0.0)), psi_target=ref.psi_target)
                errs.append(abs(s.control_energy / ref.control_energy - 1))
                times.append(s.solve_time)
            print(f"{K:>8} {d:>6} {max(errs):>12.2e} {np.median(times) * 1e3:>16.1f}")


if __name__ == "__main__":
    main()
