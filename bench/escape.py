"""The escape oracle over unsafe runs: a miss of the algorithm or a physical floor?

Run: python bench/escape.py RUN_DIR_OR_CAMPAIGN_DIR [...] [--lookahead 30] [--starts first,10,20] [--json OUT]
     python bench/escape.py --scenario paper --seed N [--set SECTION.FIELD=VALUE ...] [...]

For every pair that came within d_s (a ``paraswarm run`` output directory, every run of a
campaign directory stored with ``separation_violations > 0``, flown again from its
``campaign.toml``, or a run flown here as ``paraswarm run SCENARIO --seed N --no-compare
--no-verify-pricing [--set ...]`` flies it), replays the pair from each start (``first``:
the first predicted conflict of the pair in the run's events; a number: that many seconds
before the flown closest approach) in the run's own truth turbulence under every
combination of both vehicles' full-authority manoeuvres (paraswarm.analysis.escape), and
prints per pair and start: the flown closest approach over the window, the best
combination (first vehicle's / second's), its closest approach, whether it keeps d_s,
the best with one vehicle flying as it flew, the replay's largest distance from the
logged flight (m) and, for a ``first`` start, its event. The last line: N unsafe runs, k with an escape (misses), m without (floor).

With ``--scenario`` and a run directory, the scenario is that file (a directory's
summary.json names only the scenario).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from settings_args import add_set_argument, settings_from_args


def _fail(msg: str) -> None:
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def _starts(text: str) -> tuple:
    out = []
    for item in (s.strip() for s in text.split(",")):
        if item == "first":
            out.append("first")
            continue
        try:
            v = float(item)
        except ValueError:
            _fail(f"--starts: {item!r} is neither 'first' nor a number of seconds before the closest approach "
                  "(e.g. --starts first,10,20)")
        if not v >= 0:
            _fail(f"--starts: {item!r} must be a non-negative number of seconds before the closest approach")
        out.append(v)
    if not out:
        _fail("--starts: give at least one start (e.g. --starts first,10,20)")
    return tuple(out)


def _event(ev) -> str:
    if not ev:
        return ""
    stage = f" ({ev['stage']})" if ev.get("stage") else ""
    return f"{ev['type']}{stage}"


def print_table(results) -> None:
    """The escape table of ``results`` (RunEscape) and the summary line."""
    head = (f"{'run':<26} {'pair':>5} {'flown closest':>17} {'start':>7} {'t_start':>8} {'window':>7} "
            f"{'flown':>7} {'best manoeuvre (A / B)':<26} {'best':>7} {'escape':>6} {'one acts':>8} {'replay':>8}  first event")
    print(head)
    print("-" * len(head))
    for r in results:
        if r.note:
            print(f"{r.label:<26} note: {r.note}")
        if not r.pairs:
            print(f"{r.label:<26} no pair within d_s")
        for p in r.pairs:
            lead = f"{r.label:<26} {p.pair[0]}-{p.pair[1]:<3} {p.closest_m:7.2f} m @{p.t_closest_s:6.1f} s"
            if not p.starts:
                print(f"{lead} (no start before the closest approach)")
            for s in p.starts:
                a, b = s.best
                one = s.best_alone[2]
                print(f"{lead} {s.label:>7} {s.t_start:8.1f} {s.t_end - s.t_start:7.1f} {s.flown_closest_m:7.2f} "
                      f"{a + ' / ' + b:<26} {s.best_closest_m:7.2f} {'yes' if s.escape else 'no':>6} "
                      f"{one:8.2f} {s.replay_error_m:8.1e}  {_event(s.event)}")
                lead = " " * len(lead)
    unsafe = [r for r in results if r.pairs]
    misses = sum(r.verdict == "miss" for r in unsafe)
    print(f"{len(unsafe)} unsafe runs: {misses} with an escape = misses, {len(unsafe) - misses} without = floor"
          + (f" (d_s {unsafe[0].d_s:g} m)" if unsafe else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("targets", nargs="*", metavar="DIR",
                    help="paraswarm run output directories and campaign directories")
    ap.add_argument("--lookahead", type=float, default=30.0, help="seconds each manoeuvre is flown (default 30)")
    ap.add_argument("--starts", default="first,10,20",
                    help="'first' and seconds before the closest approach, comma-separated (default first,10,20)")
    ap.add_argument("--scenario", help="fly this scenario (name or file) here; with a run directory: its scenario file")
    ap.add_argument("--seed", type=int, help="the seed of the run flown here (default: the scenario's)")
    ap.add_argument("--json", type=Path, help="also write every result (all combinations) as JSON here")
    add_set_argument(ap)
    args = ap.parse_args()
    starts = _starts(args.starts)
    if not args.lookahead > 0:
        _fail(f"--lookahead must be a positive number of seconds, got {args.lookahead}")

    def progress(msg):
        print(msg, file=sys.stderr, flush=True)

    dirs = [Path(t) for t in args.targets]
    if not dirs:
        if args.scenario is None:
            _fail("give a run or campaign directory, or --scenario NAME_OR_FILE [--seed N] to fly one")
    else:
        if args.seed is not None or args.assignments:
            _fail("--seed and --set apply to a run flown here (--scenario without a directory)")
        for d in dirs:
            if not ((d / "runs").is_dir() or (d / "summary.json").is_file()):
                _fail(f"{d}: neither a run directory (summary.json) nor a campaign directory (runs/)")

    from paraswarm.analysis.escape import campaign_escapes, escape_run, flight_from_directory, flight_from_result

    if not dirs:
        from paraswarm.loop.coordinated import fly
        from paraswarm.scenario import ScenarioError, load_scenario

        try:
            sc = load_scenario(args.scenario)
        except (ScenarioError, ValueError, OSError) as exc:
            _fail(f"--scenario: {' '.join(str(exc).split())}")
        tree = settings_from_args(args, sc.settings.merged({"run.verify_pricing": False}, "--no-verify-pricing"))
        os.environ.setdefault("PARASWARM_CODEGEN_WAIT", "1")
        seed = sc.seed if args.seed is None else args.seed
        progress(f"flying {sc.name} seed {seed}")
        res = fly(sc, seed, tree)
        results = [escape_run(flight_from_result(res, sc, tree), args.lookahead, starts)]
    else:
        results = []
        try:
            for d in dirs:
                if (d / "runs").is_dir():
                    results += campaign_escapes(d, args.lookahead, starts, progress=progress)
                else:
                    results.append(escape_run(flight_from_directory(d, args.scenario), args.lookahead, starts))
        except ValueError as exc:
            _fail(" ".join(str(exc).split()))
    print_table(results)
    if args.json is not None:
        args.json.write_text(json.dumps([r.to_dict() for r in results], indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
