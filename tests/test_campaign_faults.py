"""Campaign provenance (paraswarm.provenance, paraswarm.campaign): run ids that name the
program, reports that say when a directory mixes programs, old parts read back, and
which stored runs a resume flies again. The faults made for real on Ray (a node killed,
the raylet killed, a flight that raises) are in tests/test_campaign.py, on its campaign."""

import json
import math
import os
import shutil
import subprocess
import sys

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from paraswarm.campaign import ResultStore, build_report, load_campaign
from paraswarm.campaign.engine import RUN_SCHEMA
from paraswarm.campaign.execute import RUN_COLUMNS, _failed
from paraswarm.campaign.spec import RunSpec
from paraswarm.cli import main
from paraswarm.provenance import PACKAGE_DIR, git_state, provenance, source_hash

#: A campaign over the built-in scenario: its run ids (nothing here flies).
SPEC = """
name = "ids-6"
scenarios = ["paper"]
seeds = { first = 1, count = 3 }

[[variant]]
name = "proposed"

[[variant]]
name = "short"
set = { "sim.max_time" = 5.0 }
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("ids") / "ids.toml"
    p.write_text(SPEC)
    return p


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
    assert "2 programs" in (tmp_path / "campaign.html").read_text()
    res = CliRunner().invoke(main, ["campaign", "report", str(tmp_path)])
    assert res.exit_code == 0 and "warning: 2 programs (code versions) among the stored runs" in res.output
    for r in old:  # one version left: no warning
        (tmp_path / "runs" / f"{r['run_id']}.parquet").unlink()
    res = CliRunner().invoke(main, ["campaign", "report", str(tmp_path)])
    assert res.exit_code == 0 and "programs" not in res.output


def test_a_library_version_tells_two_programs_apart_and_a_failure_row_names_its_code():
    from paraswarm.campaign.report import code_versions

    a, b = _row("a", 1, "same"), _row("b", 2, "same")
    a["numpy_version"], b["numpy_version"] = "2.0.0", "2.1.0"
    assert len(code_versions([a, b])) == 2
    b["numpy_version"] = "2.0.0"
    assert len(code_versions([a, b])) == 1
    spec = RunSpec(scenario="s", scenario_toml="", variant="a", settings={}, seed=1, code="abc")
    assert _failed(spec, "RuntimeError: x", 1)["code_hash"] == "abc"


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
