"""Compare the reference flights of two directories written by bench/same_flights.sh:
trajectories.csv and references.json byte for byte, the summaries' touchdowns, landing
errors, separations and solver failures exactly.

Run: python bench/compare_flights.py OUT_A OUT_B
"""

from __future__ import annotations

import filecmp
import json
import sys

FLIGHTS = ("s1", "s2", "s5o3", "s3x")
KEYS = ("touchdown", "touchdown_time_s", "landing_error_m", "min_separation_m", "solver_failures")


def main() -> int:
    a, b = sys.argv[1:3]
    same = True
    for run in FLIGHTS:
        sa = json.load(open(f"{a}/{run}/summary.json"))
        sb = json.load(open(f"{b}/{run}/summary.json"))
        csv = filecmp.cmp(f"{a}/{run}/trajectories.csv", f"{b}/{run}/trajectories.csv", shallow=False)
        ref = filecmp.cmp(f"{a}/{run}/references.json", f"{b}/{run}/references.json", shallow=False)
        diff = [k for k in KEYS if sa.get(k) != sb.get(k)]
        same &= csv and ref and not diff
        print(f"{run}: trajectories.csv identical {csv}, references.json identical {ref}, summary keys differing: "
              f"{diff or 'none'}; max landing error {sa['max_landing_error_m']!r} / {sb['max_landing_error_m']!r} m")
    print("the same flights" if same else "the flights differ")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
