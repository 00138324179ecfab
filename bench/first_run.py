"""Time from start to the first control period of ``paraswarm run paper``, with an empty
and with a warm compiled-code cache.

Run: python bench/first_run.py [--repeat 3] [--src DIR] [-- extra run options]

Each measurement is a fresh ``python -c`` process that runs the command line's ``run
paper`` (default options, output in a temporary directory) and stops at the first
control period: the closed loop's ``progress`` callback, called after the first period,
reports there and the process is ended with its builds. The time is taken by this
script from starting the process to that report, so it includes the interpreter's
start, ``import paraswarm``, the set-up, the ``t_0`` solves and the first period. Each
empty-cache run has its own empty ``PARASWARM_CACHE``; the warm runs share one that a
first run to the first period, then waiting for every build to finish
(``paraswarm.codegen.wait_builds``, where it exists), filled. ``--src`` puts another
checkout's ``src`` first on ``PYTHONPATH`` (to time an earlier version).

Printed: every run's seconds to the first control period, the C build seconds the
process had waited for by then (``paraswarm.codegen.build_time_s()``) and its first
NMPC solve time; then the medians. For the filling run: when every build had finished.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import json, os, sys, time
t_start = time.perf_counter()
import paraswarm.loop.coordinated as lc
from paraswarm import cli, codegen
fill, out, extra = sys.argv[1] == "fill", sys.argv[2], sys.argv[3:]
orig = lc.fly

def report(**kw):
    print("REPORT " + json.dumps(kw), flush=True)

def fly(*args, progress=None, **kwargs):
    def first(t, airborne, info):
        report(kind="first", t=t, child_s=time.perf_counter() - t_start, build_s=codegen.build_time_s(),
               nmpc_s=info.get("nmpc_max_s"))
        if fill and hasattr(codegen, "wait_builds"):
            codegen.wait_builds()
        report(kind="built", child_s=time.perf_counter() - t_start, build_s=codegen.build_time_s())
        sys.stdout.flush()
        os._exit(0)
    return orig(*args, progress=first, **kwargs)

lc.fly = fly
cli.main(["run", "paper", "--out", out, *extra], standalone_mode=False)
"""


def one_run(cache: str, fill: bool, src: str | None, extra: list[str]) -> dict:
    """One process to the first control period (``fill``: and on until its builds end)."""
    env = dict(os.environ, PARASWARM_CACHE=cache, MPLBACKEND="Agg")
    if src:
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    out = tempfile.mkdtemp(prefix="first_run_out_")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "fill" if fill else "first", out, *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    got = {}
    try:
        for line in proc.stdout:
            if not line.startswith("REPORT "):
                continue
            rep = json.loads(line[7:])
            if rep["kind"] == "first":
                got = dict(rep, wall_s=time.perf_counter() - t0)
                if not fill:
                    break
            else:
                got["built_wall_s"] = time.perf_counter() - t0
                break
    finally:  # the process and the builds it started (which end their compilers on SIGTERM)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            time.sleep(1.0)
        proc.wait()
        shutil.rmtree(out, ignore_errors=True)
    if "wall_s" not in got:
        raise RuntimeError(f"the run ended (code {proc.returncode}) before its first control period")
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--src", default=None, help="a checkout's src directory, first on PYTHONPATH")
    ap.add_argument("extra", nargs="*", help="options passed on to 'paraswarm run paper' (after --)")
    args = ap.parse_args()

    def show(label, r):
        nmpc = f"{1e3 * r['nmpc_s']:.0f} ms" if r.get("nmpc_s") is not None else "n/a"
        print(f"{label}: first control period at {r['wall_s']:.1f} s (C build waited for "
              f"{r['build_s']:.1f} s, first NMPC solve {nmpc})", flush=True)

    cold = []
    for i in range(args.repeat):
        cache = tempfile.mkdtemp(prefix="paraswarm_cache_")
        try:
            cold.append(one_run(cache, False, args.src, args.extra))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
        show(f"empty cache, run {i + 1}", cold[-1])
    cache = tempfile.mkdtemp(prefix="paraswarm_cache_")
    try:
        filled = one_run(cache, True, args.src, args.extra)
        show("filling run", filled)
        print(f"filling run: every build finished at {filled['built_wall_s']:.1f} s from start "
              f"({len(os.listdir(cache))} files in the cache)", flush=True)
        warm = []
        for i in range(args.repeat):
            warm.append(one_run(cache, False, args.src, args.extra))
            show(f"warm cache, run {i + 1}", warm[-1])
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    med = statistics.median
    print(f"median of {args.repeat}: empty cache {med(r['wall_s'] for r in cold):.1f} s to the first control period "
          f"(C build waited for {med(r['build_s'] for r in cold):.1f} s), warm cache "
          f"{med(r['wall_s'] for r in warm):.1f} s (C build {med(r['build_s'] for r in warm):.1f} s)")


if __name__ == "__main__":
    main()
