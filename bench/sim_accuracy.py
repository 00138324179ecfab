"""Truth-simulator accuracy: RK4 (several steps) against DOP853 at rtol 1e-11 over 150 s.

Run: python bench/sim_accuracy.py
The reference replays the recorded wind and brake schedule window by window with
SciPy's DOP853; printed is the largest position error along the flight.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from paraswarm.models import SixDOF
from paraswarm.scenario import load_scenario
from paraswarm.sim import SimConfig, TruthSimulator
from paraswarm.wind import WindField


def main() -> None:
    sc = load_scenario("paper")
    x0 = sc.initial_states()[3:4].copy()
    x0[0, 2] = 1700.0
    params = [sc.vehicle_params()[3]]
    sched = [(0.5, 0.5), (0.3, 0.7), (0.5, 0.5), (0.9, 0.4), (0.2, 0.2), (0.6, 1.0)]
    ref = None
    for dt in (0.1, 0.05, 0.025):
        sim = TruthSimulator(params, x0, WindField(3.0, "light", 1, seed=3, ids=[3]), SimConfig(dt=dt, wind_dt=0.1))
        k = 0
        while sim.t < 150.0 - 1e-9:
            sim.advance(5.0, [sched[k % 6]])
            k += 1
        t, x, u, w = sim.log.arrays()
        if ref is None:
            m = SixDOF(params[0])
            ref = [x0[0]]
            xs = x0[0].copy()
            for j in range(len(t) - 1):
                xs = solve_ivp(lambda _, y: m.rhs(y, u[j, 0], w[j, 0]), (t[j], t[j + 1]), xs, method="DOP853",
                               rtol=1e-11, atol=1e-10).y[:, -1]
                ref.append(xs)
            ref = np.array(ref)
        err = np.linalg.norm(x[:, 0, :3] - ref[: len(t), :3], axis=1)
        print(f"RK4 dt = {dt:5.3f} s: max position error over {t[-1]:.0f} s = {err.max():.2e} m "
              f"(final {err[-1]:.2e} m)")


if __name__ == "__main__":
    main()
