"""The four reference flights against their golden records in ``tests/golden/``.

Each flight is one of ``bench/same_flights.sh``'s (``paraswarm run paper --no-compare
--no-verify-pricing`` with ``--seed 1``; ``--seed 2``; ``--seed 5 --only 3``; ``--seed 3
--no-replan --no-correction --no-wind-observer``), flown in this process through
:func:`paraswarm.loop.coordinated.fly` with the settings tree the command line builds,
and digested into what ``tests/golden/<name>.json`` holds:

* the summary's outcome (:func:`paraswarm.report.run.run_summary`): assignment,
  touchdown points and times, landing errors, the closest pair with its distance and
  time, the pairs within d_s, solver failures by kind, guidance rounds and re-plans;
* each flown vehicle's state ``t, x, y, h, psi`` every :data:`SAMPLE_S` seconds of its
  flight and at its touchdown (the trajectory rows ``paraswarm run`` writes to
  ``trajectories.csv``).

Integers and lists of them (assignment, pairs, counts) must be equal. Reals are stored
rounded (:data:`DECIMALS`) and must agree within the stated tolerances
(:data:`TOLERANCE`):

* positions, distances and landing errors to :data:`POSITION_TOL_M` (0.1 mm), headings
  to :data:`HEADING_TOL_RAD`, times to :data:`TIME_TOL_S` (1 us). Measured on the
  four flights: flown with the compiled C code (a warm cache; an empty one with
  ``PARASWARM_CODEGEN_WAIT=1``; an empty one with the builds in the background, the
  first functions interpreted) and with the interpreted CasADi functions alone
  (``PARASWARM_NO_CODEGEN=1``), every stored quantity is the same to 15 decimals; a
  change of ``nmpc.q_cross`` by one part in 1e12 moves positions by at most 5e-8 m,
  times by 5e-10 s, headings by 4e-10 rad (round-off is not amplified along the
  flight), and ``nmpc.q_cross=1.01`` moves positions by 0.1 m (one vehicle alone) to
  125 m (seed 2, which then re-plans otherwise). The tolerances sit three orders of
  magnitude above the first (room for another machine's round-off) and three below
  the second; the stored decimals (:data:`DECIMALS`) are two finer than the tolerances.

The flights wait for their C code (``PARASWARM_CODEGEN_WAIT=1``, as a campaign's runs
do) so that a first run on an empty cache flies the code every later run flies. One
thing outside the code still changes a flight: an NMPC solve that exceeds
``nmpc.max_time_s`` (0.5 s) on a heavily loaded machine stops early; a failure message
reports the flight's slowest NMPC solve for that reason.

The four flights cost about a minute of CPU together (s5o3 a few seconds, s2 about 25 s
on an idle core; more while the C code builds into an empty cache); they fly in two
pytest-xdist groups (``--dist loadgroup``) of about equal cost, s1 with s3x and s2 with
s5o3.

A difference the change means to make is recorded on purpose with
``python3 scripts/regen_golden.py`` (it flies the four, prints what changed against
the stored files and rewrites them); review the diff of ``tests/golden/`` and commit it
with the change.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

GOLDEN_DIR = Path(__file__).parent / "golden"

#: The reference flights: the command-line options after ``paraswarm run paper
#: --no-compare --no-verify-pricing``, the seed, the one parafoil flown (1-based) or
#: None, and the settings those options set (``(key, value, option)``, as ``run``
#: applies them), with the pytest-xdist group each flies in.
FLIGHTS = {
    "s1": {"options": "--seed 1", "seed": 1, "only": None, "settings": (), "group": "golden-a"},
    "s2": {"options": "--seed 2", "seed": 2, "only": None, "settings": (), "group": "golden-b"},
    "s5o3": {"options": "--seed 5 --only 3", "seed": 5, "only": 3, "settings": (), "group": "golden-b"},
    "s3x": {"options": "--seed 3 --no-replan --no-correction --no-wind-observer", "seed": 3, "only": None,
            "settings": (("run.replanning", False, "--no-replan"), ("correction.enabled", False, "--no-correction"),
                         ("nmpc.wind_observer_s", 0.0, "--no-wind-observer")), "group": "golden-a"},
}
SCENARIO = "paper"
COMMON_OPTIONS = "--no-compare --no-verify-pricing"

#: Seconds between the stored trajectory samples (each vehicle's touchdown is stored too).
SAMPLE_S = 5.0
#: The columns of a stored trajectory row (``trajectories.csv``'s names).
COLUMNS = ("t", "x", "y", "h", "psi")

POSITION_TOL_M = 1e-4
HEADING_TOL_RAD = 1e-6
TIME_TOL_S = 1e-6
#: Decimals stored per kind of quantity: two finer than its tolerance.
DECIMALS = {"m": 6, "rad": 8, "s": 8}
#: Tolerance per kind of quantity.
TOLERANCE = {"m": POSITION_TOL_M, "rad": HEADING_TOL_RAD, "s": TIME_TOL_S}
#: The kind of each stored real quantity (trajectory columns and summary keys).
KIND = {"t": "s", "x": "m", "y": "m", "h": "m", "psi": "rad", "touchdown": "m", "touchdown_time_s": "s",
        "landing_error_m": "m", "min_separation_m": "m", "min_separation_time_s": "s"}
#: Summary keys stored; the reals among them are those in :data:`KIND`.
SUMMARY_KEYS = ("flown", "assignment", "touchdown", "touchdown_time_s", "landing_error_m", "min_separation_m",
                "min_separation_pair", "min_separation_time_s", "separation_violations", "solver_failures",
                "solver_failures_by_kind", "guidance_rounds", "loop_replans", "loop_conflicts_detected")

REGENERATE = "python3 scripts/regen_golden.py"


def command(name: str) -> str:
    """The command line that flies reference flight ``name``."""
    return f"paraswarm run {SCENARIO} {COMMON_OPTIONS} {FLIGHTS[name]['options']}"


def flight_settings(sc, name: str):
    """The settings tree ``paraswarm run`` flies flight ``name`` with: the scenario's,
    then the flight's options (``--no-verify-pricing`` among them)."""
    tree = sc.settings.merged({"run.verify_pricing": False}, "--no-verify-pricing")
    for key, value, option in FLIGHTS[name]["settings"]:
        tree = tree.merged({key: value}, option)
    return tree


def fly_flight(name: str, assignments=()):
    """Fly reference flight ``name`` in this process; ``assignments`` (``"section.field=value"``)
    are applied after its options, as ``--set``. Returns ``(RunResult, Scenario)``."""
    from paraswarm.loop.coordinated import fly
    from paraswarm.scenario import load_scenario
    from paraswarm.settings import parse_assignment

    sc = load_scenario(SCENARIO)
    tree = flight_settings(sc, name)
    for a in assignments:
        key, value = parse_assignment(a)
        tree = tree.merged({key: value}, "--set")
    only = FLIGHTS[name]["only"]
    return fly(sc, FLIGHTS[name]["seed"], tree, only=None if only is None else (only - 1,)), sc


def _round(v, kind: str | None):
    """``v`` (a number or nested lists) as stored: integers unchanged, reals of ``kind``
    rounded to its :data:`DECIMALS`, non-finite reals None."""
    if isinstance(v, (list, tuple)):
        return [_round(x, kind) for x in v]
    if isinstance(v, dict):
        return {k: _round(x, kind) for k, x in v.items()}
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    v = float(v)
    if not math.isfinite(v):
        return None
    return round(v, DECIMALS[kind]) + 0.0 if kind else v  # + 0.0: no "-0.0"


def trajectory_digest(rows: np.ndarray) -> dict:
    """Each vehicle's rows (``trajectories.csv``'s columns, ids 1-based) sampled every
    :data:`SAMPLE_S` seconds, and its last row when it is its touchdown.

    Parameters
    ----------
    rows : ndarray (R, 16)
        :func:`paraswarm.report.outputs.trajectory_rows`, sorted by vehicle then time.

    Returns
    -------
    dict
        ``{"<id>": [[t, x, y, h, psi], ...]}``, rounded as stored.
    """
    from paraswarm.report.outputs import TRAJECTORY_COLUMNS

    cols = [TRAJECTORY_COLUMNS.index(c) for c in COLUMNS]
    out = {}
    for vid in np.unique(rows[:, 1]).astype(int):
        r = rows[rows[:, 1] == vid]
        k = r[:, 0] / SAMPLE_S
        keep = np.abs(k - np.round(k)) < 1e-6
        keep[-1] = True  # the touchdown (or the last sample of a vehicle still airborne)
        out[str(vid)] = [[_round(row[c], KIND[name]) for c, name in zip(cols, COLUMNS)] for row in r[keep]]
    return out


def summary_digest(summary: dict) -> dict:
    """The outcome keys :data:`SUMMARY_KEYS` of a run's summary, rounded as stored."""
    return {k: _round(summary[k], KIND.get(k)) for k in SUMMARY_KEYS}


def digest(res, sc, name: str) -> dict:
    """What ``tests/golden/<name>.json`` holds of flight ``name`` flown as ``res``."""
    from paraswarm.report.outputs import trajectory_rows
    from paraswarm.report.run import run_summary

    sim = res.sim
    t, x, u, _ = sim.log.arrays()
    rows = trajectory_rows(t, x, u, sim.touchdown_time, sim.touchdown_state, sim.u)
    rows[:, 1] = np.asarray(res.flown)[rows[:, 1].astype(int) - 1] + 1  # as write_run numbers them
    return {"flight": name, "command": command(name), "columns": list(COLUMNS), "sample_s": SAMPLE_S,
            "summary": summary_digest(run_summary(res, sc)), "trajectories": trajectory_digest(rows)}


def dumps(d) -> str:
    """``d`` as JSON for review as a diff: keys sorted, two-space indent, each list of
    scalars on one line."""

    def fmt(v, ind):
        pad = "  " * ind
        if isinstance(v, dict):
            if not v:
                return "{}"
            items = [f'{pad}  {json.dumps(str(k))}: {fmt(v[k], ind + 1)}' for k in sorted(v)]
            return "{\n" + ",\n".join(items) + f"\n{pad}}}"
        if isinstance(v, list) and any(isinstance(x, (list, dict)) for x in v):
            return "[\n" + ",\n".join(f"{pad}  {fmt(x, ind + 1)}" for x in v) + f"\n{pad}]"
        return json.dumps(v, allow_nan=False)

    return fmt(d, 0) + "\n"


def load(name: str) -> dict:
    """The stored golden record of flight ``name``."""
    return json.loads((GOLDEN_DIR / f"{name}.json").read_text(encoding="utf-8"))


def differences(stored: dict, new: dict) -> list[str]:
    """What differs between two records of one flight beyond the tolerances, one line each
    (which vehicle, which quantity, when, the two values and by how much): every summary
    quantity, and of each vehicle's trajectory the first sample that differs, the
    largest difference and how many samples differ."""
    out = []

    def close(kind, a, b):
        if a is None or b is None:
            return a is b
        return abs(a - b) <= TOLERANCE[kind] + 1e-12 * max(1.0, abs(a))

    def line(where, kind, a, b):
        by = "" if a is None or b is None else f" (by {b - a:+.3g} {kind}; tolerance {TOLERANCE[kind]:g} {kind})"
        return f"{where}: stored {a!r}, now {b!r}{by}"

    def real(where, kind, a, b):
        if not close(kind, a, b):
            out.append(line(where, kind, a, b))

    s, n = stored["summary"], new["summary"]
    for k in SUMMARY_KEYS:
        a, b = s.get(k), n.get(k)
        kind = KIND.get(k)
        if kind is None:
            if a != b:
                out.append(f"summary {k}: stored {a!r}, now {b!r}")
        elif not isinstance(a, list) or not isinstance(b, list):
            real(f"summary {k}", kind, a, b)
        elif len(a) != len(b):
            out.append(f"summary {k}: stored {len(a)} values, now {len(b)}")
        else:  # one value (or (x, y)) per flown vehicle
            for vid, x, y in zip(n["flown"], a, b):
                pairs = zip(("x", "y"), x, y) if isinstance(x, list) and isinstance(y, list) else [("", x, y)]
                for axis, xx, yy in pairs:
                    real(f"parafoil {vid} {k}{' ' + axis if axis else ''}", kind, xx, yy)
    ts, tn = stored["trajectories"], new["trajectories"]
    if sorted(ts) != sorted(tn):
        out.append(f"trajectories: stored vehicles {sorted(ts, key=int)}, now {sorted(tn, key=int)}")
    for vid in sorted(set(ts) & set(tn), key=int):
        a, b = ts[vid], tn[vid]
        if len(a) != len(b):
            out.append(f"parafoil {vid} trajectory: stored {len(a)} samples (last t = {a[-1][0]} s), now {len(b)} "
                       f"(last t = {b[-1][0]} s)")
        bad = []  # (quantity and when, kind, stored, now)
        for k, (ra, rb) in enumerate(zip(a, b)):
            when = f"at touchdown (t = {ra[0]} s)" if k == len(a) - 1 else f"at t = {ra[0]} s"
            bad += [(f"{c} {when}", KIND[c], x, y) for c, x, y in zip(COLUMNS, ra, rb) if not close(KIND[c], x, y)]
        if bad:
            text = f"parafoil {vid} trajectory: {len(bad)} of {len(a) * len(COLUMNS)} values differ; first " + \
                line(*bad[0])
            moved = [v for v in bad if v[1] == "m" and v[2] is not None and v[3] is not None]
            if moved:
                worst = max(moved, key=lambda v: abs(v[3] - v[2]))
                if worst is not bad[0]:
                    text += "; largest position difference " + line(*worst)
            out.append(text)
    return out


@pytest.fixture
def codegen_wait(monkeypatch):
    """The flights wait for their C code (a first run on an empty cache flies what later runs fly)."""
    from paraswarm.codegen import wait_builds

    monkeypatch.setenv("PARASWARM_CODEGEN_WAIT", "1")
    wait_builds()  # builds earlier tests of this process started in the background


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:All-NaN slice:RuntimeWarning")  # s3x: no correction ran, no timings
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(f["group"]))
                                  for n, f in FLIGHTS.items()])
def test_reference_flight_matches_golden(name, codegen_wait):
    """Flight ``name`` lands, separates and flies as its golden record says."""
    stored = load(name)
    assert stored["command"] == command(name), f"tests/golden/{name}.json is of another command; {REGENERATE}"
    res, sc = fly_flight(name)
    new = digest(res, sc, name)
    diff = differences(stored, new)
    if diff:
        from paraswarm.report.run import run_summary

        slowest = run_summary(res, sc)["timing_s"]["nmpc_max"]
        shown = diff[:40] + ([f"... and {len(diff) - 40} more lines"] if len(diff) > 40 else [])
        pytest.fail(f"reference flight {name} ({command(name)}) differs from tests/golden/{name}.json:\n  "
                    + "\n  ".join(shown) +
                    f"\n(the flight's slowest NMPC solve took {slowest:.3f} s; one beyond nmpc.max_time_s, "
                    f"{sc.settings.nmpc.max_time_s:g} s, stops early and changes the flight on a loaded machine)"
                    f"\nIf the change of behaviour is intended, regenerate the records with {REGENERATE} "
                    f"and review the diff of tests/golden/.", pytrace=False)


class _Flown(Exception):
    """Raised by the stand-in for ``fly`` once ``paraswarm run`` has called it."""


@pytest.mark.parametrize("name", list(FLIGHTS))
def test_flights_are_the_commands_flights(name, monkeypatch, tmp_path):
    """``paraswarm run`` with the flight's command line calls ``fly`` with the seed, the
    parafoil and the settings tree :func:`fly_flight` flies (the call is intercepted;
    nothing is flown)."""
    import shlex

    from click.testing import CliRunner

    import paraswarm.loop.comparisons  # noqa: F401  imported (bound to the real fly) before the patch:
    import paraswarm.loop.coordinated as coordinated  # a first import under it would keep the stand-in
    from paraswarm.cli import main
    from paraswarm.scenario import load_scenario

    seen = {}

    def fake_fly(sc, seed=None, settings=None, *, only=None, **kw):
        seen.update(scenario=sc.name, seed=seed, settings=settings.to_dict(), only=only)
        raise _Flown

    monkeypatch.setattr(coordinated, "fly", fake_fly)
    args = shlex.split(command(name))[1:] + ["--out", str(tmp_path / "out")]
    res = CliRunner().invoke(main, args)
    assert isinstance(res.exception, _Flown), res.output
    only = FLIGHTS[name]["only"]
    assert seen["scenario"] == SCENARIO and seen["seed"] == FLIGHTS[name]["seed"]
    assert seen["only"] == (None if only is None else (only - 1,))
    assert seen["settings"] == flight_settings(load_scenario(SCENARIO), name).to_dict()


def test_differences_name_vehicle_quantity_and_amount():
    """A record differing in one vehicle's position, one touchdown time and the closest
    pair is reported on exactly those, with the amounts; within tolerance is silent."""
    base = {"summary": {"flown": [1, 2], "assignment": [0, 1], "touchdown": [[1.0, 2.0], [3.0, 4.0]],
                        "touchdown_time_s": [10.0, 11.0], "landing_error_m": [0.5, 0.6], "min_separation_m": 50.0, "min_separation_pair": [1, 2],
                        "min_separation_time_s": 3.0, "separation_violations": [], "solver_failures": 0,
                        "solver_failures_by_kind": {"nmpc": 0}, "guidance_rounds": 3, "loop_replans": 1,
                        "loop_conflicts_detected": 0},
            "trajectories": {"1": [[0.0, 1.0, 2.0, 3.0, 0.1], [5.0, 2.0, 3.0, 2.0, 0.2]],
                             "2": [[0.0, 5.0, 6.0, 7.0, 0.3]]}}
    new = json.loads(json.dumps(base))
    assert differences(base, new) == []
    new["trajectories"]["2"][0][2] += 0.5 * POSITION_TOL_M
    new["summary"]["touchdown_time_s"][0] += 0.5 * TIME_TOL_S
    assert differences(base, new) == []
    new["trajectories"]["1"][1][1] += 0.01
    new["trajectories"]["1"][1][3] += 2.0
    new["summary"]["touchdown_time_s"][1] += 0.1
    new["summary"]["min_separation_pair"] = [2, 1]
    diff = differences(base, new)
    assert len(diff) == 3, diff
    track = [d for d in diff if d.startswith("parafoil 1 trajectory: 2 of 10 values differ")]
    assert len(track) == 1, diff
    assert "first x at touchdown (t = 5.0 s): stored 2.0, now 2.01 (by +0.01 m" in track[0], track
    assert "largest position difference h at touchdown (t = 5.0 s): stored 2.0, now 4.0 (by +2 m" in track[0], track
    assert any("parafoil 2 touchdown_time_s" in d and "+0.1 s" in d for d in diff), diff
    assert any("min_separation_pair" in d for d in diff), diff


def test_dumps_is_stable_and_reads_back():
    """The records' text: the same digest gives the same text, which reads back equal."""
    d = {"b": [1, 2.5, None], "a": {"2": [[0.0, -1.25]], "10": []}, "c": "x"}
    text = dumps(d)
    assert json.loads(text) == d
    assert dumps(json.loads(text)) == text
    assert text.index('"a"') < text.index('"b"') < text.index('"c"')
    assert '[0.0, -1.25]' in text  # a row of scalars on one line
