"""Landing-planning benchmarks on the paper scenario.

Run: python bench/planning.py
Prints: one OCP solve cold and warm (median), pricing every landing point by
sensitivity against re-solving each point warm (time ratio, same process), the
sensitivity estimates' errors against the re-solves at 100 m and up to 250 m from the
centre, and allocation times for 6x6 and 1000x1000 matrices.
"""

from __future__ import annotations

import time

import numpy as np

from paraswarm import allocate
from paraswarm.models import KinematicModel
from paraswarm.planning.landing import LandingOCP, LandingProblem
from paraswarm.planning.pricing import price_points
from paraswarm.scenario import load_scenario


def main() -> LandingOCP:
    sc = load_scenario("paper")
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    ocp = LandingOCP()
    starts = sc.initial_states()[:, [0, 1, 2, 5]]
    pts = sc.landing.points_array()
    cold, warm, price_t, price_c, resolve_t = [], [], [], [], []
    table_est, table_res = [], []
    err1, err2, err1_far, err2_far = [], [], [], []
    rng = np.random.default_rng(0)
    for x0 in starts:
        pr = LandingProblem(x0=tuple(x0), model=km, target=(0.0, 0.0))
        ref = ocp.solve_best_branch(pr)
        for _ in range(3):
            c = ocp.solve(pr, psi_target=ref.psi_target)
            cold.append(c.solve_time)
            warm.append(ocp.solve(pr, warm=c).solve_time)
        price_points(ocp, ref, pts)  # first call builds the derivative function
        pp = price_points(ocp, ref, pts)
        price_t.append(pp.time_s)
        price_points(ocp, ref, pts, method="casadi")
        price_c.append(price_points(ocp, ref, pts, method="casadi").time_s)
        t0 = time.perf_counter()
        res = np.array([ocp.solve(LandingProblem(x0=tuple(x0), model=km, target=tuple(p)), warm=ref).control_energy
                        for p in pts])
        resolve_t.append(time.perf_counter() - t0)
        table_est.append(pp.second_order)
        table_res.append(res)
        err1.extend(np.abs(pp.first_order / res - 1))
        err2.extend(np.abs(pp.second_order / res - 1))
        r = rng.uniform(100, 250, 8)
        a = rng.uniform(0, 2 * np.pi, 8)
        far = np.c_[r * np.cos(a), r * np.sin(a)]
        ppf = price_points(ocp, ref, far)
        resf = np.array([ocp.solve(LandingProblem(x0=tuple(x0), model=km, target=tuple(p)), warm=ref).control_energy
                         for p in far])
        err1_far.extend(np.abs(ppf.first_order / resf - 1))
        err2_far.extend(np.abs(ppf.second_order / resf - 1))
    print(f"landing OCP ({ocp.settings.elements} elements, degree {ocp.settings.degree}, {ocp.n_w} variables)")
    print(f"  cold solve median {np.median(cold) * 1e3:7.2f} ms   warm solve median {np.median(warm) * 1e3:7.2f} ms")
    P, Rt = np.sum(price_t), np.sum(resolve_t)
    print(f"pricing 6 points x 6 parafoils: sensitivity {P * 1e3:.1f} ms, warm re-solves {Rt * 1e3:.1f} ms, "
          f"ratio {P / Rt:.3f}")
    print(f"  CasADi's solver forward derivative instead: {np.sum(price_c) * 1e3:.1f} ms, "
          f"ratio {np.sum(price_c) / Rt:.3f}")
    print("paper scenario, second-order estimate / re-solved R (rows parafoils, columns landing points):")
    for i, (e, r) in enumerate(zip(table_est, table_res)):
        cells = "  ".join(f"{a:.5f}/{b:.5f}" for a, b in zip(e, r))
        print(f"  {i + 1}: {cells}   max rel. err {np.max(np.abs(e / r - 1)):.1e}")
    print(f"  points 100 m from centre: max rel. error first order {max(err1):.2e}, second order {max(err2):.2e}")
    print(f"  points 100-250 m:         max rel. error first order {max(err1_far):.2e}, "
          f"second order {max(err2_far):.2e}")
    for n in (6, 1000):
        R = np.random.default_rng(1).uniform(0, 1, (n, n))
        allocate(R)
        t0 = time.perf_counter()
        reps = 50 if n == 6 else 3
        for _ in range(reps):
            allocate(R)
        print(f"allocation {n}x{n}: {(time.perf_counter() - t0) / reps * 1e3:.3f} ms")
    return ocp  # kept alive to interpreter exit, where the MUMPS teardown banner is silenced


if __name__ == "__main__":
    _ocp = main()
