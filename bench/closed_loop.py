"""One parafoil's closed loop (Algorithm 2 without coordination) over many seeds.

Run: python bench/closed_loop.py [--seeds 20] [--first 1] [--levels light,moderate] [--dispersion F]
[--set SECTION.FIELD=VALUE ...]
(``--levels none --dispersion 0`` flies the nominal vehicle in still air plus the
constant wind: the loop's own error floor.)
Seed k flies parafoil ((k - 1) mod 6) + 1 of the paper scenario with its own dispersion and
turbulence. Prints, per turbulence level and for the loop with and without the
moving-horizon correction (eq. 26): landing error to
the assigned point (mean, max), cross-track and altitude tracking error (RMS), the
range of lambda, and the NMPC / correction / guidance solve times (the paper's Fig.
10-11 as numbers).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from paraswarm.loop.single import fly_single
from paraswarm.scenario import load_scenario

from settings_args import add_set_argument, settings_from_args


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first", type=int, default=1, help="first seed")
    ap.add_argument("--levels", default="light,moderate")
    ap.add_argument("--dispersion", type=float, default=None,
                    help="3-sigma aerodynamic dispersion (default: the scenario's 0.05)")
    add_set_argument(ap)
    args = ap.parse_args()
    base = load_scenario("paper")
    tree = settings_from_args(args, base.settings)
    if args.dispersion is not None:
        base = dataclasses.replace(base, vehicle=dataclasses.replace(base.vehicle, aero_dispersion=args.dispersion))
    configs = [("no correction", tree.replace(correction={"enabled": False})),
               ("correction (eq. 26)", tree)]
    for level in args.levels.split(","):
        sc = dataclasses.replace(base, wind=dataclasses.replace(base.wind, turbulence=level))
        print(f"\n{level} turbulence, dispersion {sc.vehicle.aero_dispersion:g}, {args.seeds} seeds "
              f"from {args.first} (parafoil = (seed - 1) mod 6 + 1)")
        print(f"  {'loop':<22} {'mean err':>8} {'max err':>8} {'xtrack rms':>10} {'dh rms':>7} "
              f"{'lambda_h':>13} {'lambda_d':>13} {'nmpc med/max ms':>16} {'corr max ms':>11} {'guid max ms':>11}")
        for name, settings in configs:
            errs, xt, dh, lh, ld, nm, cm, gm = [], [], [], [], [], [], [], []
            for seed in range(args.first, args.first + args.seeds):
                r = fly_single(sc, (seed - 1) % 6, seed, settings)
                errs.append(r.landing_error_m)
                tr = np.array(r.tracking)
                xt.append(np.sqrt(np.mean(tr[:, 1] ** 2)))
                dh.append(np.sqrt(np.mean(tr[:, 2] ** 2)))
                lh += [c[1] for c in r.corrections]
                ld += [c[2] for c in r.corrections]
                nm += r.nmpc_times_s
                cm += r.correction_times_s
                gm += r.guidance_times_s
            rng = (lambda v: f"[{min(v):+.2f},{max(v):+.2f}]" if v else "-")  # noqa: E731
            print(f"  {name:<22} {np.mean(errs):8.2f} {np.max(errs):8.2f} {np.mean(xt):10.2f} {np.mean(dh):7.2f} "
                  f"{rng(lh):>13} {rng(ld):>13} {np.median(nm) * 1e3:7.2f}/{np.max(nm) * 1e3:6.2f} "
                  f"{(max(cm) * 1e3 if cm else 0):11.2f} {max(gm) * 1e3:11.1f}", flush=True)
            print(f"    errors: {np.round(errs, 1).tolist()}", flush=True)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"(total {time.perf_counter() - t0:.0f} s)")
