"""How far the agents' broadcast intents are from where the vehicles then fly.

Run: python bench/intent_error.py [--scenario paper] [--seeds 1-3] [--set SECTION.FIELD=VALUE ...]

Flies each seed with the separation assurance on (``assurance.enabled``), records every
intent an agent broadcasts (the NMPC's horizon extended along its reference, anchored on
the measurement as the coordinator uses it the next period) and compares its position
``tau`` seconds ahead with the vehicle's flown position then. Prints, per look-ahead,
the median and 90th percentile of one vehicle's 3-D error and of the error of a pair's
distance (the difference of two vehicles' errors along their line of sight, over the
pairs within 200 m), beside the closed-form standard deviation of the pair's relative
turbulent drift (``paraswarm.wind.drift.relative_drift_std``) at the flight's mean
height: what a conflict prediction over that look-ahead can know.
"""

from __future__ import annotations

import argparse

import numpy as np

from paraswarm.coordination import assurance as assurance_module
from paraswarm.loop.coordinated import fly
from paraswarm.models.trim import kinematic_speeds
from paraswarm.scenario import load_scenario
from paraswarm.wind.drift import relative_drift_std

from settings_args import add_set_argument, settings_from_args

LOOKAHEADS_S = (2, 5, 8, 10, 15, 20)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seeds", default="1-3")
    add_set_argument(ap)
    args = ap.parse_args()
    lo, hi = (int(v) for v in args.seeds.split("-"))
    sc = load_scenario(args.scenario)
    tree = settings_from_args(args).merged({"assurance.enabled": True}, "intent_error")
    T = 1.0 / sc.rates.control_hz
    records = []  # (seed, agent, t made, (M, 3) intent at t + (l + 1) T)
    original = assurance_module.SeparationAssurance.take

    def take(self, agent, t, intent, u_next, tracking=None):
        if intent is not None:
            records.append((current[0], agent, float(t), np.asarray(intent, float).copy()))
        return original(self, agent, t, intent, u_next, tracking)

    assurance_module.SeparationAssurance.take = take
    single = {tau: [] for tau in LOOKAHEADS_S}
    pair = {tau: [] for tau in LOOKAHEADS_S}
    heights = []
    current = [0]
    for seed in range(lo, hi + 1):
        current[0] = seed
        res = fly(sc, seed, tree)
        t, x = res.sim.log.arrays()[:2]
        flown = {a: k for k, a in enumerate(res.flown)}
        heights.append(float(np.nanmean(x[:, :, 2])) - sc.landing.altitude)
        made = {}
        for s, a, tm, P in records:
            if s == seed:
                made[(a, round(tm, 6))] = P

        def actual(k, when):
            i = int(round(when / res.sim.config.wind_dt))
            return x[i, k, :3] if i < len(t) and np.all(np.isfinite(x[i, k, :3])) else None

        for (a, tm), P in made.items():
            k = flown[a]
            # the coordinator uses an intent made at tm at tm + T, anchored on the measurement then
            here = actual(k, tm + T)
            nxt = actual(k, tm + 2 * T)
            if here is None or nxt is None:
                continue
            v = (nxt - here) / T  # the measured velocity, as the anchor takes it (navigation exact)
            anchor = here + T * v - P[0]
            for tau in LOOKAHEADS_S:
                j = int(round(tau / T)) - 1
                if j >= len(P):
                    continue
                flown_pos = actual(k, tm + T + tau)
                if flown_pos is None:
                    continue
                single[tau].append(float(np.linalg.norm(P[j] + anchor - flown_pos)))
                for (b, tb), Q in made.items():
                    if b <= a or tb != tm:
                        continue
                    kb = flown[b]
                    hb, nb = actual(kb, tm + T), actual(kb, tm + 2 * T)
                    fb = actual(kb, tm + T + tau)
                    if hb is None or nb is None or fb is None or j >= len(Q) or np.linalg.norm(here - hb) > 200:
                        continue
                    qb = Q[j] + (hb + (nb - hb) - Q[0])
                    pred = float(np.linalg.norm(P[j] + anchor - qb))
                    real = float(np.linalg.norm(flown_pos - fb))
                    pair[tau].append(real - pred)
    ks = kinematic_speeds(None, sc.vehicle.trim_brake)
    h = float(np.mean(heights))
    print(f"{args.scenario}, seeds {lo}-{hi}, world {sc.wind.turbulence_field}, turbulence {sc.wind.turbulence}; "
          f"mean height {h:.0f} m")
    print(f"{'tau s':>6} {'vehicle median m':>17} {'vehicle P90 m':>14} {'pair distance median |e| m':>27} "
          f"{'pair P90 |e| m':>15} {'pair bias m':>12} {'drift sigma m':>14} {'samples':>8}")
    for tau in LOOKAHEADS_S:
        e, d = np.array(single[tau]), np.array(pair[tau])
        sig = float(relative_drift_std(np.array([tau]), np.array([1.0, 0.0, 0.0]), 60.0, h,
                                       float(np.hypot(ks.v_h, ks.v_d)), str(sc.wind.turbulence),
                                       sc.wind.turbulence_field)[0])
        print(f"{tau:>6} {np.median(e) if e.size else np.nan:>17.1f} {np.percentile(e, 90) if e.size else np.nan:>14.1f} "
              f"{np.median(np.abs(d)) if d.size else np.nan:>27.1f} "
              f"{np.percentile(np.abs(d), 90) if d.size else np.nan:>15.1f} {np.mean(d) if d.size else np.nan:>12.1f} "
              f"{sig:>14.1f} {d.size:>8}")


if __name__ == "__main__":
    main()
