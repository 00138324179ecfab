"""A held turn in a uniform wind against the still-air turn drifted by the wind.

In a wind steady and uniform in ground axes the air is an inertial frame: a vehicle's
flight relative to it is the still-air flight, its track the still-air track drifted by
``w t``. Flies, by DOP853 to ``rtol`` 1e-10, the trim at ``delta_s`` 0.5 for ``--seconds``
under each held command, in still air and in the wind ``--wind``, and prints how far the
windy track ends from the drifted still-air one: with the 6-DOF model as it is
(``v_B' = v_a' - omega x C w``, docs/model.md) and without its frame term (the rate of
the air-relative velocity taken as ``v_B'``), beside the turn flown.

    python bench/galilean.py --wind 3,0,0 --seconds 60
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.integrate import solve_ivp

from paraswarm.models import SixDOF
from paraswarm.models.sixdof import ground_to_body
from paraswarm.models.trim import trim

#: Held commands (delta_s, delta_a): a hard and a moderate turn, straight flight.
COMMANDS = ((0.4, 0.6), (0.25, 0.3), (0.25, 0.0))


def _body(att) -> np.ndarray:
    return np.asarray(ground_to_body(*att), dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--wind", default="3,0,0", help="wind in ground axes x, y, down (m/s)")
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    w = np.array([float(v) for v in args.wind.split(",")])
    m = SixDOF()
    x0 = trim(None, 0.5, 0.0).state.copy()
    x0w = x0.copy()
    x0w[6:9] += _body(x0[3:6]) @ w

    def without_term(t, x, u):
        f = m.rhs_sa(x, u, w)
        f[6:9] += np.cross(x[9:12], _body(x[3:6]) @ w)  # the frame term taken out again
        return f

    kw = dict(method="DOP853", rtol=1e-10, atol=1e-8)
    T = args.seconds
    drift = np.array([w[0], w[1], -w[2]]) * T  # the state holds h up
    print(f"wind {w.tolist()} m/s, {T:g} s held from the trim at delta_s 0.5")
    print(f"{'delta_s':>7} {'delta_a':>7} {'turned rad':>10} {'model m':>10} {'without frame term m':>21}")
    for u in COMMANDS:
        still = solve_ivp(lambda t, x: m.rhs_sa(x, u, (0, 0, 0)), (0, T), x0, **kw).y[:, -1]
        windy = solve_ivp(lambda t, x: m.rhs_sa(x, u, w), (0, T), x0w, **kw).y[:, -1]
        old = solve_ivp(lambda t, x: without_term(t, x, u), (0, T), x0w, **kw).y[:, -1]
        target = still[:3] + drift
        print(f"{u[0]:7.2f} {u[1]:7.2f} {still[5] - x0[5]:10.2f} {np.linalg.norm(windy[:3] - target):10.2e} "
              f"{np.linalg.norm(old[:3] - target):21.2f}")


if __name__ == "__main__":
    main()
