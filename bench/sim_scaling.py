"""Truth-simulator cost: 6 and 100 parafoils over 150 s of flight, and the ratio.

Run: python bench/sim_scaling.py [--repeat 3]
Prints wall times (best of the repeats) and the ratio t(100) / t(6); a swarm that cost
100 single flights would show a ratio of 100/6 = 16.7.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from paraswarm.models import ParafoilParams, glide
from paraswarm.sim import SimConfig, TruthSimulator
from paraswarm.wind import WindField


def fly(n: int, duration: float = 150.0, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    params = [ParafoilParams().dispersed(rng, 0.05) for _ in range(n)]
    x0 = np.tile(glide(None, 0.5).state, (n, 1))
    x0[:, 0] = rng.uniform(-800, 800, n)
    x0[:, 1] = rng.uniform(-800, 800, n)
    x0[:, 2] = 2500.0  # airborne for the whole 150 s
    u = np.column_stack([rng.uniform(0.3, 0.6, n), rng.uniform(0.3, 0.6, n)])
    sim = TruthSimulator(params, x0, WindField(3.0, "light", n, seed=seed), SimConfig())
    t0 = time.perf_counter()
    sim.advance(duration, u)
    wall = time.perf_counter() - t0
    assert np.all(sim.airborne) and abs(sim.t - duration) < 1e-9
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    fly(2, 5.0)  # warm-up: builds or loads the compiled step once
    t6 = min(fly(6) for _ in range(args.repeat))
    t100 = min(fly(100) for _ in range(args.repeat))
    t1 = min(fly(1) for _ in range(args.repeat))
    print("truth simulator, 150 s of flight, RK4 dt = 0.05 s, wind window 0.1 s, light Dryden")
    print(f"  1 parafoil:    {t1:7.3f} s wall  ({150 / t1:6.0f}x real time)")
    print(f"  6 parafoils:   {t6:7.3f} s wall  ({150 / t6:6.0f}x real time)")
    print(f"  100 parafoils: {t100:7.3f} s wall  ({150 / t100:6.0f}x real time)")
    print(f"  ratio t(100)/t(6) = {t100 / t6:.2f}   (100/6 = {100 / 6:.1f} if cost were per vehicle)")
    print(f"  ratio t(100)/(100 t(1)) = {t100 / (100 * t1):.3f}")


if __name__ == "__main__":
    main()
