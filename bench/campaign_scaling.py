"""Campaign engine scaling: the same runs in one process, then on Ray with 1 and 2 workers.

Run: python bench/campaign_scaling.py [--runs 8] [--repeat 3] [--scenario paper] [--only 2]

Prints, per repetition and as medians: the wall time of the runs flown one after the
other in this process (:func:`paraswarm.campaign.execute.fly_run`, after a warm-up run),
Ray's start-up (``ray.init`` to a usable cluster), the workers' one-time warm-up (two
runs of other seeds: each worker process builds its solvers once), the campaign's wall
time on the warm workers with 1 and with 2 of them (``run_campaign`` into a fresh
directory: scheduling, serialisation, storing each run's Parquet parts), the speed-up of
2 workers against 1 and Ray's overhead per run, (Ray 1-worker wall - in-process wall) /
runs. Targets: speed-up >= 1.8, overhead <= 0.5 s per run.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
import time

from paraswarm.campaign import parse_campaign, run_campaign
from paraswarm.campaign.execute import fly_run


def _spec(scenario: str, runs: int, only: int | None, first: int = 1):
    raw = {"name": "scaling", "scenarios": [scenario], "seeds": {"first": first, "count": runs},
           "variant": [{"name": "default"}]}
    if only is not None:
        raw["only"] = only
    return parse_campaign(raw, "<bench>")


def _on_ray(spec, warm, workers: int) -> tuple[float, float, float]:
    """Ray's start-up, the workers' warm-up (each builds its solvers once, flying one run
    of ``warm``), and the wall time of ``spec`` on the warm workers."""
    import ray

    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    ray.cluster_resources()
    startup = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        t1 = time.perf_counter()
        run_campaign(warm, d, workers=workers, progress=False)
        warmup = time.perf_counter() - t1
    with tempfile.TemporaryDirectory() as d:
        t2 = time.perf_counter()
        res = run_campaign(spec, d, workers=workers, progress=False)
        wall = time.perf_counter() - t2
    ray.shutdown()
    assert res.failed == 0, "a run failed"
    return startup, warmup, wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--only", type=int, default=2, help="fly this parafoil alone (0: all of them)")
    args = ap.parse_args()
    spec = _spec(args.scenario, args.runs, args.only or None)
    warm = _spec(args.scenario, 2, args.only or None, first=1000)  # other seeds: one run per worker
    runs = spec.runs()
    fly_run(runs[0])  # the C compilation is on disk before anything is timed
    rows = []
    print(f"{args.runs} runs of {args.scenario}{f' (parafoil {args.only} alone)' if args.only else ''}")
    print(f"{'rep':>3} {'in-process s':>12} {'ray start s':>11} {'warm-up s':>9} {'ray 1 s':>8} {'ray 2 s':>8} "
          f"{'speed-up':>8} {'overhead s/run':>14}")
    for k in range(args.repeat):
        t0 = time.perf_counter()
        for r in runs:
            fly_run(r)
        local = time.perf_counter() - t0
        s1, u1, w1 = _on_ray(spec, warm, 1)
        s2, u2, w2 = _on_ray(spec, warm, 2)
        row = (local, (s1 + s2) / 2, (u1 + u2) / 2, w1, w2, w1 / w2, (w1 - local) / args.runs)
        rows.append(row)
        print(f"{k + 1:3d} {row[0]:12.1f} {row[1]:11.1f} {row[2]:9.1f} {row[3]:8.1f} {row[4]:8.1f} {row[5]:8.2f} "
              f"{row[6]:14.2f}", flush=True)
    med = [statistics.median(c) for c in zip(*rows)]
    print(f"median {med[0]:9.1f} {med[1]:11.1f} {med[2]:9.1f} {med[3]:8.1f} {med[4]:8.1f} {med[5]:8.2f} "
          f"{med[6]:14.2f}")
    print(f"speed-up at 2 workers against 1: {med[5]:.2f} (target >= 1.8); Ray overhead per run on warm workers: "
          f"{med[6]:.2f} s (target <= 0.5); Ray start-up {med[1]:.1f} s; the workers' one-time warm-up (their "
          f"solvers built, two runs) {med[2]:.1f} s")


if __name__ == "__main__":
    main()
