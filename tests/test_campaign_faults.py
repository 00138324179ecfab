"""Campaign provenance and infrastructure failures (paraswarm.provenance,
paraswarm.campaign.engine): run ids that name the program, reports that say when a
directory mixes programs, and campaigns that survive a lost Ray node or a lost Ray
runtime, with the faults made for real: a second Ray node killed, this machine's raylet
killed, a flight that raises."""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from paraswarm.campaign import ResultStore, build_report, load_campaign, run_campaign
from paraswarm.campaign.engine import RUN_SCHEMA
from paraswarm.campaign.execute import RUN_COLUMNS, _failed
from paraswarm.campaign.spec import RunSpec
from paraswarm.cli import main
from paraswarm.provenance import PACKAGE_DIR, git_state, provenance, source_hash

#: The two parafoils of tests/test_campaign.py (about 40 s of flight each run), no
#: wall-clock limits on the solves, so that a run flies the same on any load.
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

SPEC = """
name = "faults-6"
scenarios = ["low-pair.toml"]
seeds = { first = 1, count = 3 }

[[variant]]
name = "proposed"

[[variant]]
name = "short"
set = { "sim.max_time" = 5.0 }     # still airborne at 5 s: the flight raises, every run fails
"""

N_RUNS = 6
TIMING = ("rtf_median", "rtf_min")


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    (d / "low-pair.toml").write_text(SCENARIO)
    p = d / "faults.toml"
    p.write_text(SPEC)
    return p


def _flight_stats(stats):
    from paraswarm.jsonutil import clean_json

    return clean_json({sc: {v: {k: x for k, x in g.items() if k not in TIMING} for v, g in per.items()}
                       for sc, per in stats["groups"].items()})


def _rows(out):
    return {p.name[:-len(".parquet")]: pq.read_table(p).to_pylist()[0] for p in (Path(out) / "runs").glob("*.parquet")}


# ---------------------------------------------------------------- provenance
def test_source_hash_names_the_files_content(tmp_path):
    copy = tmp_path / "paraswarm"
    shutil.copytree(PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_hash(copy) == source_hash()  # the same files: the same program
    f = copy / "planning" / "landing.py"
    f.write_text(f.read_text() + "\n# an edit\n")
    edited = source_hash(copy)
    assert edited != source_hash()
    (copy / "planning" / "landing.py").rename(copy / "planning" / "landing2.py")
    assert source_hash(copy) not in (edited, source_hash())  # a renamed file is another program


def test_a_changed_source_file_gives_new_run_ids(spec_file, tmp_path):
    """The run ids of a campaign computed by a copy of the package with one comment added
    (another interpreter, the copy on its path) differ from this package's, one by one."""
    ids = [r.run_id for r in load_campaign(spec_file).runs()]
    assert all(r.code == source_hash() for r in load_campaign(spec_file).runs())
    src = tmp_path / "src"
    shutil.copytree(PACKAGE_DIR, src / "paraswarm", ignore=shutil.ignore_patterns("__pycache__"))

    def ids_of(root):
        code = ("import json, sys; from paraswarm.campaign import load_campaign; "
                f"print(json.dumps([r.run_id for r in load_campaign({str(spec_file)!r}).runs()]))")
        out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(root)},
                             capture_output=True, text=True, timeout=300, check=True)
        return json.loads(out.stdout)

    assert ids_of(src) == ids  # an unchanged copy: the same runs
    f = src / "paraswarm" / "control" / "nmpc.py"
    f.write_text(f.read_text() + "\n# a comment changes the program's identity\n")
    other = ids_of(src)
    assert len(other) == len(ids) and not set(other) & set(ids)


def test_a_run_id_changes_with_each_of_its_parts():
    base = RunSpec(scenario="s", scenario_toml="x", variant="v", settings={"a": 1}, seed=1, code="c1")
    variants = [RunSpec(scenario="s", scenario_toml="y", variant="v", settings={"a": 1}, seed=1, code="c1"),
                RunSpec(scenario="s", scenario_toml="x", variant="v", settings={"a": 2}, seed=1, code="c1"),
                RunSpec(scenario="s", scenario_toml="x", variant="v", settings={"a": 1}, seed=2, code="c1"),
                RunSpec(scenario="s", scenario_toml="x", variant="v", settings={"a": 1}, seed=1, only=1, code="c1"),
                RunSpec(scenario="s", scenario_toml="x", variant="v", settings={"a": 1}, seed=1, code="c2")]
    assert len({base.run_id, *(v.run_id for v in variants)}) == 6


def test_provenance_names_the_program_and_its_libraries():
    import casadi
    import numpy
    import platform

    p = provenance()
    assert p["code_hash"] == source_hash() and len(p["code_hash"]) == 16
    assert (p["casadi_version"], p["numpy_version"], p["python_version"]) == (
        casadi.__version__, numpy.__version__, platform.python_version())
    commit, dirty = git_state()
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PACKAGE_DIR, capture_output=True, text=True)
    if head.returncode == 0:  # an editable install from a checkout
        assert commit == head.stdout.strip() and isinstance(dirty, bool)
    else:
        assert (commit, dirty) == ("", None)


def _row(run_id, seed, code, commit="abc", status="ok", error=""):
    row = _failed(RunSpec(scenario="s", scenario_toml="", variant="a", settings={}, seed=seed, code=code), error, 1)
    row.update(run_id=run_id, status=status, n_parafoils=1, max_landing_error_m=1.0, mean_landing_error_m=1.0,
               min_separation_m=math.inf, real_time_factor=1.0, code_hash=code, git_commit=commit, git_dirty=False)
    return row


def _manifest(out, ids):
    (out / "manifest.json").write_text(json.dumps({
        "name": "mixed", "variants": [{"name": "a", "set": {}}], "scenarios": ["s"], "seeds": [1, 2, 3],
        "only": None, "run_ids": ids, "engine": {"name": "ray", "version": "x", "workers": 1}}))


def test_the_report_says_when_a_directory_holds_runs_of_two_code_versions(tmp_path):
    """Two runs flown by one program, three by another (the campaign as last run): the
    statistics count the three, and the report and the command say two versions are stored."""
    store = ResultStore(tmp_path)
    store.ensure()
    old = [_row(f"old{s}", s, "1111", "c-old") for s in (1, 2)]
    new = [_row(f"new{s}", s, "2222", "c-new") for s in (1, 2, 3)]
    for r in old + new:
        store.write({"run": r, "landings": []})
    _manifest(tmp_path, [r["run_id"] for r in new])
    stats = build_report(tmp_path)
    assert stats["n_runs_stored"] == 3 and stats["n_runs_not_counted"] == 2
    assert stats["groups"]["s"]["a"]["n_runs"] == 3
    assert [(v["code_hash"], v["runs"], v["counted"], v["git_commits"]) for v in stats["code_versions"]] == [
        ("2222", 3, 3, ["c-new"]), ("1111", 2, 0, ["c-old"])]
    assert "2 code versions" in (tmp_path / "campaign.html").read_text()
    res = CliRunner().invoke(main, ["campaign", "report", str(tmp_path)])
    assert res.exit_code == 0 and "warning: 2 code versions among the stored runs" in res.output
    for r in old:  # one version left: no warning
        (tmp_path / "runs" / f"{r['run_id']}.parquet").unlink()
    res = CliRunner().invoke(main, ["campaign", "report", str(tmp_path)])
    assert res.exit_code == 0 and "code versions" not in res.output


def test_parts_written_without_provenance_read_back_as_unrecorded(tmp_path):
    """A run row written before the provenance columns existed reads with them null, and
    counts as one 'unrecorded' version."""
    store = ResultStore(tmp_path)
    store.ensure()
    row = _row("legacy", 1, "x")
    cols = [c for c in RUN_COLUMNS if c not in ("code_hash", "git_commit", "git_dirty", "node_id")]
    table = pa.Table.from_pylist([{c: row[c] for c in cols}], schema=pa.schema([RUN_SCHEMA.field(c) for c in cols]))
    pq.write_table(table, tmp_path / "runs" / "legacy.parquet")
    runs, _ = store.read()
    assert runs[0]["code_hash"] is None and runs[0]["git_dirty"] is None and runs[0]["seed"] == 1
    _manifest(tmp_path, ["legacy"])
    assert [v["code_hash"] for v in build_report(tmp_path)["code_versions"]] == ["unrecorded"]


def test_engine_failures_stored_by_an_earlier_version_are_flown_again(tmp_path):
    """A resume flies the runs with no row and the rows that hold a Ray system error (an
    earlier version stored lost runs as failed); --retry-failed also the flights that raised."""
    store = ResultStore(tmp_path)
    store.ensure()
    rows = [_row("ok", 1, "c"), _row("raised", 2, "c", status="failed", error="RuntimeError: airborne"),
            _row("lost", 3, "c", status="failed", error="LocalRayletDiedError: The task's local raylet died"),
            _row("node", 4, "c", status="failed", error="NodeDiedError: node died")]
    for r in rows:
        store.write({"run": r, "landings": []})
    ids = ["ok", "raised", "lost", "node", "new"]
    assert store.to_fly(ids) == ["lost", "node", "new"]
    assert store.to_fly(ids, retry_failed=True) == ["raised", "lost", "node", "new"]


# ---------------------------------------------------------------- on Ray, faults made for real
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


@pytest.fixture(scope="module")
def undisturbed(ray, spec_file, tmp_path_factory):
    """The campaign flown without faults (the test run's Ray): the statistics to match."""
    out = tmp_path_factory.mktemp("undisturbed")
    res = run_campaign(load_campaign(spec_file), out, progress=False)
    assert (res.total, res.flown, res.failed) == (N_RUNS, N_RUNS, N_RUNS // 2)
    return out, build_report(out)


@pytest.mark.xdist_group("ray")
def test_a_flight_that_raises_is_stored_failed_and_retry_failed_flies_it_again(undisturbed, spec_file, tmp_path):
    src, stats = undisturbed
    rows = _rows(src)
    failed = {i: r for i, r in rows.items() if r["status"] == "failed"}
    assert len(failed) == N_RUNS // 2 and all("still airborne" in r["error"] and r["attempts"] == 2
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
    assert (res.flown, res.skipped) == (0, N_RUNS)  # a plain resume keeps them
    res = run_campaign(spec, out, progress=False, retry_failed=True)
    assert (res.flown, res.failed, res.skipped) == (N_RUNS // 2, N_RUNS // 2, N_RUNS // 2)
    again = _rows(out)
    assert all("still airborne" in again[i]["error"] for i in failed)  # flown again, the same failure
    assert _flight_stats(build_report(out)) == _flight_stats(stats)


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_a_campaign_finishes_on_the_other_node_when_a_node_dies(undisturbed, spec_file, tmp_path):
    """A Ray cluster of two one-CPU nodes on this machine; once the second node has flown a
    run, it is killed (its raylet and workers, SIGKILL) while it flies the next. The
    campaign finishes on the head: every run stored exactly once, the lost one flown
    again, the statistics the undisturbed campaign's, both nodes in the manifest."""
    port = _free_port()
    head = subprocess.Popen(["ray", "start", "--head", "--block", "--num-cpus", "1", "--port", str(port),
                             "--include-dashboard", "false", "--disable-usage-stats"], env=_ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = None
    try:
        address = f"127.0.0.1:{port}"
        _wait_for(lambda: subprocess.run(["ray", "status", "--address", address], env=_ENV,
                                         capture_output=True).returncode == 0, 120, "the head node")
        node = subprocess.Popen(["ray", "start", "--address", address, "--block", "--num-cpus", "1",
                                 "--disable-usage-stats"], env=_ENV, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        _wait_for(lambda: "/2.0 CPU" in subprocess.run(["ray", "status", "--address", address], env=_ENV,
                                                          capture_output=True, text=True).stdout, 120,
                  "the second node")
        out = tmp_path / "cluster"
        proc = subprocess.Popen(_campaign_cmd(spec_file, out, "--address", address, "--workers", "2"), env=_ENV,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def node_ids():
            return {r["node_id"] for r in _rows(out).values()} if (out / "runs").exists() else set()

        manifest = out / "manifest.json"
        _wait_for(manifest.exists, 300, "the manifest")
        nodes = json.loads(manifest.read_text())["nodes"]
        assert len(nodes) == 2
        _wait_for(lambda: len(node_ids()) == 2 or proc.poll() is not None, 600, "a run on each node")
        assert proc.poll() is None, proc.communicate()
        stored_before = len(_rows(out))
        _kill([node.pid, *_descendants(node.pid)])  # the whole node, at once
        node.wait(timeout=30)
        stdout, stderr = proc.communicate(timeout=900)
        assert proc.returncode == 0, stderr[-3000:]
        assert "flown again after the engine lost them" in stdout, stdout
        rows = _rows(out)
        assert len(rows) == N_RUNS and stored_before < N_RUNS
        assert sorted(rows) == sorted(json.loads(manifest.read_text())["run_ids"])
        assert all(r["status"] == "ok" for r in rows.values() if r["variant"] == "proposed")
        assert not any("Error" in (r["error"] or "") and "still airborne" not in r["error"] for r in rows.values())
        m = json.loads(manifest.read_text())
        assert {r["node_id"] for r in rows.values()} == set(m["nodes"]) and len(m["nodes"]) == 2  # runs on both
        _, ref = undisturbed
        assert _flight_stats(build_report(out)) == _flight_stats(ref)
    finally:
        for p in (node, head):
            if p is not None:
                _kill([*_descendants(p.pid), p.pid])


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_a_lost_local_runtime_stops_the_campaign_and_the_same_command_completes_it(undisturbed, spec_file,
                                                                                   tmp_path):
    """The campaign's own local Ray loses its raylet (SIGKILL) after the first stored run:
    the command stops with status 75 and the message (what was stored, what was lost,
    the command to resume), no lost run stored; the same command again completes it with
    every run stored once and the undisturbed campaign's statistics."""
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
    assert 1 <= len(rows) < N_RUNS
    assert not any("Raylet" in (r["error"] or "") or "RayError" in (r["error"] or "") for r in rows.values())
    again = subprocess.run(cmd, env=_ENV, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"{N_RUNS - len(rows)} runs flown, {len(rows)} already stored" in again.stdout
    rows = _rows(out)
    assert len(rows) == N_RUNS and sorted(rows) == sorted(json.loads((out / "manifest.json").read_text())["run_ids"])
    _, ref = undisturbed
    assert _flight_stats(build_report(out)) == _flight_stats(ref)
