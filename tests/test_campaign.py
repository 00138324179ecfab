"""Campaigns (paraswarm.campaign): statistics against closed forms, the spec's validation,
and campaigns flown end to end on Ray (one Ray for the whole test run: conftest's ``ray``),
interrupted and resumed, and disturbed by faults made for real: a second Ray node killed,
the campaign's own raylet killed, a flight that raises."""

import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from paraswarm.campaign import (CampaignError, ResultStore, build_report, load_campaign, paired_difference,
                                radial_percentiles, run_campaign, wilson_interval)
from paraswarm.campaign.engine import RUN_SCHEMA
from paraswarm.campaign.stats import bootstrap_mean_interval, group_stats
from paraswarm.cli import main
from paraswarm.provenance import source_hash
from paraswarm.scenario import loads_scenario

Z95 = 1.959963984540054

#: Two parafoils released 400 m up, 200 m apart: a flight of about 40 s. No wall-clock
#: limit on the solves: the flights must not depend on the machine's load (the first run
#: on a machine flies interpreted functions while their C compiles, several times slower).
SCENARIO = """
name = "low-pair"
seed = 1
[wind]
speed = 3.0
turbulence = "light"
[landing]
safety_distance = 50.0
points = { circle_radius = 100.0 }
[settings.nmpc]
max_time_s = 1000.0
[settings.landing]
max_cpu_time = 1000.0
[[parafoil]]
position = [-350.0, -100.0, 400.0]
[[parafoil]]
position = [-350.0, 100.0, 420.0]
"""


# ------------------------------------------------------------------ statistics
@pytest.mark.parametrize("n", [1, 7, 100, 1001])
def test_radial_percentiles_of_evenly_spaced_misses(n):
    """Misses 1, 2, ..., n: the p-th percentile (linear between order statistics) is
    1 + (n - 1) p / 100; CEP50 is the median."""
    miss = np.arange(1, n + 1, dtype=float)
    np.random.default_rng(0).shuffle(miss)
    got = radial_percentiles(np.append(miss, np.nan), (50, 90, 99))
    np.testing.assert_allclose(got, [1 + (n - 1) * p / 100 for p in (50, 90, 99)], rtol=1e-12)
    assert all(math.isnan(v) for v in radial_percentiles([]))


def test_cep_of_a_circular_gaussian():
    """Radial miss of a circular normal with sigma s is Rayleigh: CEP50 = s sqrt(2 ln 2)
    = 1.1774 s, CEP90 = s sqrt(2 ln 10) = 2.1460 s."""
    rng = np.random.default_rng(3)
    r = np.hypot(*rng.normal(0.0, 10.0, size=(2, 200_000)))
    cep50, cep90, _ = radial_percentiles(r)
    assert cep50 == pytest.approx(10 * math.sqrt(2 * math.log(2)), rel=0.01)
    assert cep90 == pytest.approx(10 * math.sqrt(2 * math.log(10)), rel=0.01)


@pytest.mark.parametrize("k, n", [(0, 10), (5, 10), (10, 10), (1, 100), (37, 250)])
def test_wilson_interval_against_its_closed_form(k, n):
    """The interval's ends are the roots of (p - k/n)^2 = z^2 p (1 - p) / n."""
    lo, hi = wilson_interval(k, n)
    for p in (lo, hi):
        assert (p - k / n) ** 2 == pytest.approx(Z95 ** 2 * p * (1 - p) / n, abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    if k == 0:
        assert lo == 0.0 and hi == pytest.approx(Z95 ** 2 / (n + Z95 ** 2), rel=1e-12)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_bootstrap_interval_of_a_mean():
    """A constant sample's interval is that constant; a large normal sample's is close to
    the normal one, mean +- 1.96 s / sqrt(n)."""
    assert bootstrap_mean_interval(np.full(30, 2.5)) == (2.5, 2.5)
    d = np.random.default_rng(1).normal(1.0, 2.0, 400)
    lo, hi = bootstrap_mean_interval(d)
    half = Z95 * d.std(ddof=1) / math.sqrt(d.size)
    assert lo == pytest.approx(d.mean() - half, abs=0.1 * half) and hi == pytest.approx(d.mean() + half,
                                                                                         abs=0.1 * half)
    assert bootstrap_mean_interval(d) == (lo, hi)  # seeded: the same data give the same interval


def _run(seed, variant="a", err=1.0, sep=80.0, viol=0, status="ok"):
    return {"run_id": f"{variant}{seed}", "scenario": "s", "variant": variant, "seed": seed, "status": status,
            "mean_landing_error_m": err, "max_landing_error_m": err, "min_separation_m": sep,
            "separation_violations": viol, "real_time_factor": 10.0, "solver_failures": 0, "d_s": 50.0}


def test_group_stats_and_paired_difference_on_synthetic_rows():
    runs = [_run(s, viol=int(s <= 3), sep=40.0 if s <= 3 else 60.0 + s) for s in range(1, 21)]
    runs.append(_run(21, status="failed"))
    landings = [{"landing_error_m": float(e), "scenario": "s", "variant": "a"} for e in range(1, 41)]
    g = group_stats(runs, landings)
    assert g["n_runs"] == 21 and g["n_failed"] == 1 and g["n_landings"] == 40
    assert g["cep50_m"] == pytest.approx(20.5) and g["max_m"] == 40.0 and g["within_10m"] == 0.25
    assert g["violation_runs"] == 3 and g["violation_rate"] == pytest.approx(3 / 20)
    assert g["violation_rate_ci95"] == list(wilson_interval(3, 20))
    assert g["min_separation_min_m"] == 40.0
    other = [_run(s, "b", err=1.0 + 0.5 * (s % 2)) for s in range(1, 21)]
    d = paired_difference(runs, other)
    assert d["n_pairs"] == 20 and d["mean"] == pytest.approx(0.25)
    assert d["ci95"][0] <= 0.25 <= d["ci95"][1]


# ------------------------------------------------------------------ the spec
@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("campaign") / "low-pair.toml"
    p.write_text(SCENARIO)
    return p


def _spec(path, body):
    path.write_text(body)
    return path


@pytest.mark.parametrize("body, message", [
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = { first = 1, cont = 2 }\n',
     "unknown field 'seeds.cont' (did you mean 'seeds.count'?)"),
    ('name = "x"\nscenarios = ["nowhere.toml"]\nseeds = [1]\n', "field 'scenarios[1]': nowhere.toml: no such"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1, 1]\n', "field 'seeds': a seed is listed twice"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\nonly = 3\n',
     "field 'only': scenario 'low-pair.toml' has parafoils 1..2, got 3"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\n[[variant]]\nname = "v"\n'
     'set = { "nmpc.q_landng" = 3 }\n', "variant 'v': unknown setting 'nmpc.q_landng' (did you mean"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\n[[variant]]\nname = "v"\nsett = {}\n',
     "unknown field 'variant[1].sett' (did you mean 'variant[1].set'?)"),
    ('name = "x"\nscenario = ["low-pair.toml"]\n', "unknown field 'scenario' (did you mean 'scenarios'?)"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\n[[variant]]\nname = "v"\n'
     'wind = { turbulence_field = "common" }\n', "variant 'v'.wind: field 'wind.turbulence_field': expected one of"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\n[[variant]]\nname = "v"\nwind = 3\n',
     "field 'variant[1].wind': expected a table of [wind] fields"),
    ('name = "x"\nscenarios = ["low-pair.toml"]\nseeds = [1]\n[[variant]]\nname = "v"\n'
     'navigation = { latency_s = 0.15 }\n', "variant 'v'.navigation: field 'navigation.latency_s': must be a multiple"),
])
def test_bad_campaign_files_exit_2_naming_the_key(scenario_file, body, message):
    spec = _spec(scenario_file.parent / "bad.toml", body)
    with pytest.raises(CampaignError) as err:
        load_campaign(spec)
    assert message in str(err.value) and str(err.value).startswith(str(spec))
    res = CliRunner().invoke(main, ["campaign", "run", str(spec), "--out", str(scenario_file.parent / "o")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1 and message in res.stderr


def test_runs_and_their_ids(scenario_file):
    spec = load_campaign(_spec(scenario_file.parent / "ids.toml",
                               'name = "ids"\nscenarios = ["low-pair.toml", "paper"]\nseeds = [3, 4]\n'
                               '[[variant]]\nname = "a"\n[[variant]]\nname = "b"\nset = { "nmpc.q_landing" = 40 }\n'))
    runs = spec.runs()
    assert len(runs) == 8 and len({r.run_id for r in runs}) == 8
    assert [(r.scenario, r.variant, r.seed) for r in runs[:4]] == [
        ("low-pair.toml", "a", 3), ("low-pair.toml", "a", 4), ("low-pair.toml", "b", 3), ("low-pair.toml", "b", 4)]
    assert runs[2].settings["nmpc"]["q_landing"] == 40.0 and runs[0].settings["nmpc"]["q_landing"] == 20.0
    again = load_campaign(scenario_file.parent / "ids.toml").runs()
    assert [r.run_id for r in again] == [r.run_id for r in runs]  # the same inputs, the same ids


def test_a_wind_variant_replaces_the_scenarios_wind_fields(scenario_file):
    spec = load_campaign(_spec(scenario_file.parent / "air.toml",
                               'name = "air"\nscenarios = ["low-pair.toml"]\nseeds = [3]\n[[variant]]\nname = "own"\n'
                               '[[variant]]\nname = "shared"\nwind = { turbulence_field = "shared", speed = 5.0 }\n'))
    own, shared = (loads_scenario(r.scenario_toml) for r in spec.runs())
    assert own.wind.turbulence_field == "per-vehicle" and own.wind.speed == 3.0
    assert shared.wind.turbulence_field == "shared" and shared.wind.speed == 5.0
    assert shared.wind.turbulence == own.wind.turbulence and shared.parafoils == own.parafoils


def test_a_navigation_variant_replaces_the_scenarios_navigation(scenario_file):
    spec = load_campaign(_spec(scenario_file.parent / "nav.toml",
                               'name = "nav"\nscenarios = ["low-pair.toml"]\nseeds = [3]\n[[variant]]\nname = "exact"\n'
                               '[[variant]]\nname = "noisy"\nnavigation = { position_std_m = 2.0, latency_s = 0.2 }\n'))
    exact, noisy = (loads_scenario(r.scenario_toml) for r in spec.runs())
    assert exact.navigation.exact and (noisy.navigation.position_std_m, noisy.navigation.latency_s) == (2.0, 0.2)


# ------------------------------------------------------------------ on Ray
SPEC = """
name = "pair-3"
scenarios = ["low-pair.toml"]
seeds = { first = 1, count = 3 }

[[variant]]
name = "proposed"

[[variant]]
name = "short"
set = { "sim.max_time" = 15.0 }     # still airborne at 15 s: every run fails
"""

#: Statistics that depend on the machine's speed, not on the flights.
TIMING = ("rtf_median", "rtf_min")


def _flight_stats(stats):
    """The statistics of the flights (NaN as None, so that they compare), without timing."""
    from paraswarm.jsonutil import clean_json

    return clean_json({sc: {v: {k: x for k, x in g.items() if k not in TIMING} for v, g in per.items()}
                       for sc, per in stats["groups"].items()})


#: A campaign flown on other workers in another order: its statistics to round-off (the
#: stored runs are the same flights; a mean over landings summed from other parts can
#: differ in its last bit).
ROUND_OFF = 1e-12


def _same_flight_stats(a, b):
    """Whether two campaigns' flight statistics agree: counts and lists exactly, numbers to
    :data:`ROUND_OFF` relative."""
    fa, fb = _flight_stats(a), _flight_stats(b)

    def same(x, y):
        if isinstance(x, dict):
            return isinstance(y, dict) and x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
        if isinstance(x, list):
            return isinstance(y, list) and len(x) == len(y) and all(map(same, x, y))
        if isinstance(x, float) and isinstance(y, float):
            return x == pytest.approx(y, rel=ROUND_OFF, abs=1e-300)
        return x == y

    return same(fa, fb)


def _rows(out):
    """The stored run rows by run id."""
    return {p.name[:-len(".parquet")]: pq.read_table(p).to_pylist()[0] for p in (Path(out) / "runs").glob("*.parquet")}


@pytest.fixture(scope="module")
def campaign(ray, scenario_file):
    spec_path = _spec(scenario_file.parent / "pair-3.toml", SPEC)
    out = scenario_file.parent / "pair-3"
    res = run_campaign(load_campaign(spec_path), out, progress=False, spec_text=SPEC)
    return spec_path, out, res, build_report(out)


@pytest.mark.xdist_group("ray")
def test_a_campaign_stores_every_run_once_with_its_statistics(campaign):
    spec_path, out, res, stats = campaign
    assert (res.total, res.flown, res.failed) == (6, 6, 3)
    runs, landings = ResultStore(out).read()
    assert sorted(r["run_id"] for r in runs) == sorted(json.loads((out / "manifest.json").read_text())["run_ids"])
    ok = [r for r in runs if r["variant"] == "proposed"]
    assert all(r["status"] == "ok" and r["n_parafoils"] == 2 for r in ok) and len(landings) == 6
    bad = [r for r in runs if r["variant"] == "short"]
    assert all(r["status"] == "failed" and r["attempts"] == 2 and "RuntimeError" in r["error"] for r in bad)
    g = stats["groups"]["low-pair.toml"]
    miss = [x["landing_error_m"] for x in landings]
    assert g["proposed"]["n_landings"] == 6 and g["proposed"]["cep50_m"] == pytest.approx(np.median(miss))
    assert g["short"]["n_failed"] == 3 and g["short"]["n_landings"] == 0
    assert json.loads((out / "stats.json").read_text())["engine"]["name"] == "ray"
    for x in landings:
        assert x["landing_error_m"] == pytest.approx(math.hypot(x["error_along_wind_m"], x["error_across_wind_m"]))


@pytest.mark.xdist_group("ray")
def test_a_campaign_run_is_the_flight_paraswarm_run_makes(campaign, scenario_file):
    from paraswarm.loop.coordinated import fly
    from paraswarm.scenario import load_scenario

    _, out, _, _ = campaign
    runs, landings = ResultStore(out).read()
    row = next(r for r in runs if r["variant"] == "proposed" and r["seed"] == 2)
    sc = load_scenario(scenario_file)
    res = fly(sc, 2, sc.settings)
    mine = sorted((x["parafoil"], x["landing_error_m"]) for x in landings if x["run_id"] == row["run_id"])
    assert mine == [(a + 1, float(e)) for a, e in zip(res.flown, res.landing_error_m)]  # to the bit


@pytest.mark.xdist_group("ray")
def test_stored_parts_read_back_with_duckdb_and_pandas(campaign):
    duckdb = pytest.importorskip("duckdb")
    pd = pytest.importorskip("pandas")
    _, out, _, stats = campaign
    q = duckdb.sql(f"select variant, median(landing_error_m) as cep50 from read_parquet('{out}/landings/*.parquet') "
                   "group by variant").fetchall()
    assert q == [("proposed", pytest.approx(stats["groups"]["low-pair.toml"]["proposed"]["cep50_m"]))]
    df = pd.read_parquet(out / "runs")
    assert len(df) == 6 and set(df["status"]) == {"ok", "failed"}


@pytest.mark.xdist_group("ray")
def test_an_interrupted_campaign_resumes_to_the_same_statistics(campaign, scenario_file, tmp_path):
    """SIGINT to a campaign in a subprocess: it stops with status 130 keeping what it
    finished; the same command again flies the rest; every run is stored once and the
    statistics equal the uninterrupted campaign's."""
    spec_path, _, _, reference = campaign
    out = tmp_path / "again"
    cmd = [sys.executable, "-m", "paraswarm.cli", "campaign", "run", str(spec_path), "--out", str(out),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None and len(list((out / "runs").glob("*.parquet"))) < 1:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)  # as Ctrl-C; the command handles it even if its parent ignores SIGINT
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err
    stored = len(list((out / "runs").glob("*.parquet")))
    assert 1 <= stored < 6
    assert not list(out.rglob("*.tmp"))  # nothing half-written
    res = run_campaign(load_campaign(spec_path), out, progress=False)
    assert res.skipped == stored and res.flown == 6 - stored
    runs, _ = ResultStore(out).read()
    assert len(runs) == len({r["run_id"] for r in runs}) == 6
    assert _flight_stats(build_report(out)) == _flight_stats(reference)


def _descendants(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _kill(pids) -> None:
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(cond, timeout_s, what):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if cond():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def _campaign_cmd(spec_file, out, *extra):
    return [sys.executable, "-m", "paraswarm.cli", "campaign", "run", str(spec_file), "--out", str(out), *extra]


_ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "RAY_USAGE_STATS_ENABLED": "0"}
#: Ray's command line, of this interpreter's Ray (``ray`` need not be on the PATH).
_RAY = [sys.executable, "-m", "ray.scripts.scripts"]


@pytest.mark.xdist_group("ray")
def test_a_flight_that_raises_is_stored_failed_and_retry_failed_flies_it_again(campaign, tmp_path):
    spec_file, src, _, stats = campaign
    rows = _rows(src)
    failed = {i: r for i, r in rows.items() if r["status"] == "failed"}
    assert len(failed) == 3 and all("still airborne" in r["error"] and r["attempts"] == 2
                                              for r in failed.values())
    assert sorted(f["seed"] for f in stats["failures"]["low-pair.toml"]["short"]) == [1, 2, 3]
    assert "proposed" not in stats["failures"]["low-pair.toml"]
    assert all(r["code_hash"] == source_hash() and r["node_id"] for r in rows.values())
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    for i in failed:  # mark the stored failures, to see them replaced
        t = pq.read_table(out / "runs" / f"{i}.parquet").to_pylist()
        t[0]["error"] = "marked"
        pq.write_table(pa.Table.from_pylist(t, schema=RUN_SCHEMA), out / "runs" / f"{i}.parquet")
    spec = load_campaign(spec_file)
    res = run_campaign(spec, out, progress=False)
    assert (res.flown, res.skipped) == (0, 6)  # a plain resume keeps them
    res = run_campaign(spec, out, progress=False, retry_failed=True)
    assert (res.flown, res.failed, res.skipped) == (3, 3, 3)
    again = _rows(out)
    assert all("still airborne" in again[i]["error"] for i in failed)  # flown again, the same failure
    assert _flight_stats(build_report(out)) == _flight_stats(stats)


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_a_campaign_finishes_on_the_other_node_when_a_node_dies(campaign, tmp_path):
    """A Ray cluster of two one-CPU nodes on this machine; while a worker of the second node
    flies a run (its process title ``ray::fly_run``), the node is killed (its raylet and
    workers, SIGKILL). The campaign finishes on the head: every run stored exactly once,
    the lost one flown again, the statistics the undisturbed campaign's, both nodes in the
    manifest and every stored run from one of them."""
    spec_file, _, _, ref = campaign
    port = _free_port()
    head = subprocess.Popen([*_RAY, "start", "--head", "--block", "--num-cpus", "1", "--port", str(port),
                             "--include-dashboard", "false", "--disable-usage-stats"], env=_ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = None
    try:
        address = f"127.0.0.1:{port}"
        _wait_for(lambda: subprocess.run([*_RAY, "status", "--address", address], env=_ENV,
                                         capture_output=True).returncode == 0, 120, "the head node")
        node = subprocess.Popen([*_RAY, "start", "--address", address, "--block", "--num-cpus", "1",
                                 "--disable-usage-stats"], env=_ENV, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        _wait_for(lambda: "/2.0 CPU" in subprocess.run([*_RAY, "status", "--address", address], env=_ENV,
                                                          capture_output=True, text=True).stdout, 120,
                  "the second node")
        out = tmp_path / "cluster"
        proc = subprocess.Popen(_campaign_cmd(spec_file, out, "--address", address, "--workers", "2"), env=_ENV,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def flying_on_node():
            """Whether a worker of the second node is executing a run."""
            for pid in _descendants(node.pid):
                try:
                    if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::fly_run"):
                        return True
                except OSError:
                    continue
            return False

        manifest = out / "manifest.json"
        _wait_for(manifest.exists, 300, "the manifest")
        nodes = json.loads(manifest.read_text())["nodes"]
        assert len(nodes) == 2
        _wait_for(lambda: flying_on_node() or proc.poll() is not None, 600, "a run on the second node")
        assert proc.poll() is None, proc.communicate()
        stored_before = len(_rows(out)) if (out / "runs").exists() else 0
        _kill([node.pid, *_descendants(node.pid)])  # the whole node, at once
        node.wait(timeout=30)
        stdout, stderr = proc.communicate(timeout=900)
        assert proc.returncode == 0, stderr[-3000:]
        assert "flown again after the engine lost them" in stdout, stdout
        rows = _rows(out)
        assert len(rows) == 6 and stored_before < 6
        assert sorted(rows) == sorted(json.loads(manifest.read_text())["run_ids"])
        assert all(r["status"] == "ok" for r in rows.values() if r["variant"] == "proposed")
        assert not any("Error" in (r["error"] or "") and "still airborne" not in r["error"] for r in rows.values())
        m = json.loads(manifest.read_text())
        assert {r["node_id"] for r in rows.values()} <= set(m["nodes"]) and len(m["nodes"]) == 2
        assert _same_flight_stats(build_report(out), ref)
    finally:
        for p in (node, head):
            if p is not None:
                _kill([*_descendants(p.pid), p.pid])


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_a_lost_local_runtime_stops_the_campaign_and_the_same_command_completes_it(campaign, tmp_path):
    """The campaign's own local Ray loses its raylet (SIGKILL) after the first stored run:
    the command stops with status 75 and the message (what was stored, what was lost,
    the command to resume), no lost run stored; the same command again completes it with
    every run stored once and the undisturbed campaign's statistics."""
    spec_file, _, _, ref = campaign
    out = tmp_path / "local"
    cmd = _campaign_cmd(spec_file, out, "--workers", "2")
    proc = subprocess.Popen(cmd, env=_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: (out / "runs").exists() and len(list((out / "runs").glob("*.parquet"))) >= 1
                  or proc.poll() is not None, 600, "a stored run")
        assert proc.poll() is None, proc.communicate()
        raylets = [p for p in _descendants(proc.pid) if "raylet" in _cmdline(p).split(" ")[0]]
        assert raylets, [_cmdline(p)[:80] for p in _descendants(proc.pid)]
        _kill(raylets)
        _, stderr = proc.communicate(timeout=600)
    finally:
        leftovers = _descendants(proc.pid)
        proc.kill()
        _kill(leftovers)
    assert proc.returncode == 75, stderr[-3000:]
    assert "the Ray runtime was lost" in stderr and "resume with: paraswarm campaign run" in stderr, stderr[-3000:]
    rows = _rows(out)
    assert 1 <= len(rows) < 6
    assert not any("Raylet" in (r["error"] or "") or "RayError" in (r["error"] or "") for r in rows.values())
    again = subprocess.run(cmd, env=_ENV, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"{6 - len(rows)} runs flown, {len(rows)} already stored" in again.stdout
    rows = _rows(out)
    assert len(rows) == 6 and sorted(rows) == sorted(json.loads((out / "manifest.json").read_text())["run_ids"])
    assert _same_flight_stats(build_report(out), ref)


@pytest.mark.xdist_group("ray")
def test_campaign_report_rebuilds_from_the_parts(campaign, tmp_path):
    _, out, _, stats = campaign
    (out / "stats.json").unlink()
    res = CliRunner().invoke(main, ["campaign", "report", str(out)])
    assert res.exit_code == 0, res.output
    assert _flight_stats(json.loads((out / "stats.json").read_text())) == _flight_stats(stats)
    missing = CliRunner().invoke(main, ["campaign", "report", str(tmp_path)])
    assert missing.exit_code == 2 and "no campaign here" in missing.stderr


@pytest.mark.xdist_group("ray")
def test_campaign_page_renders_in_headless_chromium(campaign, chromium, tmp_path):
    exe = chromium
    _, out, _, _ = campaign
    html_text = (out / "campaign.html").read_text()
    assert html_text.count("Plotly.newPlot") == 4 and "<script src" not in html_text and "<link" not in html_text
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
           f"--user-data-dir={tmp_path / 'profile'}",
           "--virtual-time-budget=10000", "--dump-dom", (out / "campaign.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    assert 'data-errors="0"' in dom
    assert dom.count('data-drawn="1"') == 4 and "main-svg" in dom


_REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted(_REPO.glob("campaigns/*.toml")) + sorted(_REPO.glob("experiments/*/campaign.toml"))
RECORD_MARK = "Flown with settings since removed:"


def _shipped_name(path: Path) -> str:
    """campaigns/NAME.toml and experiments/NAME/campaign.toml are both named NAME."""
    return path.parent.name if path.parent.parent.name == "experiments" else path.stem


def _removed_fields(path: Path) -> list[str]:
    """The settings an experiment's README.md declares removed since it was flown
    (the line ``Flown with settings since removed: `a.b`, `c.d`.``), or none."""
    readme = path.parent / "README.md"
    if path.name != "campaign.toml" or not readme.is_file():
        return []
    line = next((ln for ln in readme.read_text().splitlines() if ln.startswith(RECORD_MARK)), "")
    return re.findall(r"`([a-z_]+\.[a-z_0-9]+)`", line)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.relative_to(_REPO).as_posix() for p in SHIPPED])
def test_every_shipped_campaign_file_loads_and_says_how_to_run_it(path):
    """The campaign files under campaigns/ and experiments/ validate, are named after their
    file (campaigns/NAME.toml) or directory (experiments/NAME/campaign.toml), fly distinct
    runs, and their header says the command that runs them. An experiment whose README
    declares settings removed since it was flown is a record: its file must then fail to
    load on one of those settings (so the declaration cannot go stale), and is checked
    for its name and header only."""
    text = path.read_text()
    assert f"# Run: paraswarm campaign run {path.relative_to(_REPO).as_posix()} --out " in text
    removed = _removed_fields(path)
    if removed:
        assert tomllib.loads(text)["name"] == _shipped_name(path)
        with pytest.raises(CampaignError) as err:
            load_campaign(path)
        assert any(f.split(".")[1] in str(err.value) for f in removed), str(err.value)
        return
    spec = load_campaign(path)
    assert spec.name == _shipped_name(path)
    ids = [r.run_id for r in spec.runs()]
    assert len(ids) == len(set(ids)) == len(spec.scenarios) * len(spec.variants) * len(spec.seeds)
