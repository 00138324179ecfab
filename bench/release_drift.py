"""How far independent turbulence moves two released parafoils relative to each other.

Flies the paper scenario's release (Table 1) open loop at the trim brake for
``--seconds`` over seeds ``--seeds``, with the scenario's turbulence and without it,
and prints, for a pair, the change of its vertical and horizontal gaps: the share of the
plan's separation that the air, not the guidance, removes. Beside it, the Dryden
prediction for two vehicles in independent fields: each one's vertical displacement has
variance ``2 sigma_w^2 T^2 (t / T - 1 + exp(-t / T))`` (a first-order Gauss-Markov
gust, ``T = L_w / V``), the pair's relative one ``sqrt(2)`` times its standard deviation.

    python bench/release_drift.py --pair 2,3 --seeds 11-40
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from paraswarm.scenario import load_scenario
from paraswarm.settings import Settings
from paraswarm.sim.simulator import TruthSimulator
from paraswarm.wind.dryden import intensities, scale_lengths
from paraswarm.wind.field import WindField


def drift(sc, seed: int, turbulence: str, seconds: float, pair: tuple[int, int]) -> tuple[float, float]:
    """(change of the vertical gap, change of the horizontal gap) of ``pair`` (0-based), m."""
    params = sc.vehicle_params(seed)
    wind = WindField(sc.wind.speed, turbulence, sc.n, seed=seed, ids=list(range(sc.n)))
    sim = TruthSimulator(params, sc.initial_states(), wind, sc.sim_config(Settings().sim))
    i, j = pair
    x0 = sim.x.copy()
    sim.advance(seconds, np.tile([sc.vehicle.trim_brake] * 2, (sc.n, 1)))
    x1 = sim.x
    dv = abs(x1[j, 2] - x1[i, 2]) - abs(x0[j, 2] - x0[i, 2])
    dh = np.hypot(*(x1[j, :2] - x1[i, :2])) - np.hypot(*(x0[j, :2] - x0[i, :2]))
    return float(dv), float(dh)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pair", default="2,3", help="two 1-based parafoil ids")
    ap.add_argument("--seeds", default="11-40", help="FIRST-LAST")
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args(argv)
    sc = load_scenario("paper")
    pair = tuple(int(v) - 1 for v in a.pair.split(","))
    first, last = (int(v) for v in a.seeds.split("-"))
    seeds = range(first, last + 1)
    calm = drift(sc, seeds[0], "none", a.seconds, pair)
    rows = np.array([drift(sc, s, sc.wind.turbulence, a.seconds, pair) for s in seeds])
    h = float(np.mean(sc.initial_states()[list(pair), 2]))
    sw = float(np.asarray(intensities(h, sc.wind.turbulence)[2]))
    T = float(np.asarray(scale_lengths(h, sc.wind.turbulence)[2])) / 19.0
    t = a.seconds
    rel = math.sqrt(2.0) * sw * T * math.sqrt(2.0 * (t / T - 1.0 + math.exp(-t / T)))
    print(f"paper release, pair {a.pair}, {t:.0f} s open loop at trim, seeds {a.seeds}")
    print(f"  without turbulence: vertical gap {calm[0]:+.1f} m, horizontal gap {calm[1]:+.1f} m")
    print(f"  with {sc.wind.turbulence} turbulence: vertical gap change median {np.median(rows[:, 0]):+.1f} m, "
          f"std {rows[:, 0].std(ddof=1):.1f} m, min {rows[:, 0].min():+.1f} m; horizontal median "
          f"{np.median(rows[:, 1]):+.1f} m, std {rows[:, 1].std(ddof=1):.1f} m, min {rows[:, 1].min():+.1f} m")
    print(f"  Dryden, independent fields at {h:.0f} m: sigma_w {sw:.2f} m/s, T {T:.0f} s, relative vertical "
          f"displacement std {rel:.1f} m")


if __name__ == "__main__":
    main()
