"""Conflict detection: the swept check against every pair at every tick.

Run: python bench/conflicts.py [--sizes 24,48,100] [--repeat 5] [--duration 300]

N straight constant-sink trajectories (the collocation polynomial is exact for them)
scattered over a square sized for the count, for ``--duration`` s on the 0.1 s clock.
Prints per N the median time of :func:`detect_conflicts` (swept: boxes per window, sort
and sweep; clock samples cached after the first call, as in a replanning pass) and of
the exhaustive check (:func:`separation_history`, every pair at every tick, then the
minimum per pair), their ratio, and that both found the same conflicts.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from paraswarm.planning.collocation import radau_basis
from paraswarm.planning.conflicts import detect_conflicts, separation_history
from paraswarm.planning.trajectory import KinematicTrajectory


def straight(p0, v, duration, elements=30):
    basis = radau_basis(3)
    tau = np.concatenate([[0.0], ((np.arange(elements)[:, None] + basis.tau[1:][None, :]) / elements).ravel()])
    t = tau * duration
    nodes = np.c_[p0[0] + v[0] * t, p0[1] + v[1] * t, p0[2] + v[2] * t, np.zeros_like(t)]
    return KinematicTrajectory(t0=0.0, duration=duration, nodes=nodes, controls=np.zeros(elements), basis=basis)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="24,48,100")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=300.0)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'N':>5} {'swept ms':>9} {'exhaustive ms':>14} {'ratio':>6} {'conflicts':>9} same")
    for n in (int(v) for v in args.sizes.split(",")):
        half = 80.0 * np.sqrt(n)
        trajs = [straight((*rng.uniform(-half, half, 2), 1500.0 + rng.uniform(-30, 30)),
                          (*rng.uniform(-12, 12, 2), -5.0), args.duration) for _ in range(n)]
        sw, ex = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            rep = detect_conflicts(trajs, 70.0)
            sw.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            h = separation_history(trajs, 0.1)
            with np.errstate(invalid="ignore"):
                dmin = np.nanmin(np.where(np.isnan(h.distance), np.inf, h.distance), axis=1)
            brute = {h.pairs[p] for p in np.flatnonzero(dmin < 70.0)}
            ex.append(time.perf_counter() - t0)
        same = brute == {(c.i, c.j) for c in rep.conflicts}
        a, b = statistics.median(sw), statistics.median(ex)
        print(f"{n:>5} {1e3 * a:>9.1f} {1e3 * b:>14.1f} {b / a:>6.1f} {len(rep.conflicts):>9} {same}", flush=True)


if __name__ == "__main__":
    main()
