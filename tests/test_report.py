"""`paraswarm run`: the fixed summary keys, the files, the figures and report.html in Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

SUMMARY_KEYS = {"scenario", "seed", "n_parafoils", "landing_points", "assignment", "touchdown", "touchdown_time_s",
                "landing_error_m", "max_landing_error_m", "mean_landing_error_m", "max_distance_to_center_m",
                "min_separation_m", "min_separation_pair", "separation_violations", "timing_s", "solver_failures",
                "wall_time_s", "real_time_factor"}
TIMING_KEYS = {"pricing", "allocation", "replanning_max", "guidance_max", "nmpc_median", "nmpc_max", "correction_max"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from click.testing import CliRunner

    from paraswarm.cli import main

    out = tmp_path_factory.mktemp("run")
    res = CliRunner().invoke(main, ["run", "--out", str(out), "--seed", "2"])
    assert res.exit_code == 0, res.output
    return out


def test_summary_has_the_fixed_keys_and_consistent_values(run_dir):
    s = json.loads((run_dir / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s) and TIMING_KEYS <= set(s["timing_s"])
    assert s["scenario"] == "paper" and s["seed"] == 2 and s["n_parafoils"] == 6 and s["complete"] is True
    pts = np.array(s["landing_points"])
    td = np.array(s["touchdown"])
    err = np.hypot(*(td - pts[s["assignment"]]).T)
    np.testing.assert_allclose(err, s["landing_error_m"], rtol=1e-9)
    assert s["max_landing_error_m"] == pytest.approx(err.max())
    assert s["mean_landing_error_m"] == pytest.approx(err.mean())
    assert sorted(s["assignment"]) == list(range(6))
    # flight separation recomputed from trajectories.csv (airborne pairs, 0.1 s samples)
    rows = np.loadtxt(run_dir / "trajectories.csv", delimiter=",", skiprows=1)
    t = np.round(rows[:, 0], 4)
    grid = np.unique(t[np.isclose(t * 10, np.round(t * 10))])
    pos = np.full((len(grid), 6, 3), np.nan)
    for r, tt in zip(rows, t):
        k = np.searchsorted(grid, tt)
        if k < len(grid) and grid[k] == tt:
            pos[k, int(r[1]) - 1] = r[2:5]
    d = [np.nanmin(np.linalg.norm(pos[:, i] - pos[:, j], axis=1)) for i in range(6) for j in range(i + 1, 6)]
    assert min(d) == pytest.approx(s["min_separation_m"], abs=0.05)
    assert s["real_time_factor"] == pytest.approx(max(s["touchdown_time_s"]) / s["wall_time_s"])
    assert {"no_correction", "no_replan"} <= set(s["companions"])


def test_run_writes_events_references_and_every_figure(run_dir):
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    types = {e["type"] for e in events}
    assert {"allocation", "touchdown"} <= types
    assert sum(e["type"] == "touchdown" for e in events) == 6
    refs = json.loads((run_dir / "references.json").read_text())
    assert len(refs["agents"]) == 6
    for a in refs["agents"]:
        assert a["updates"][0]["kind"] == "assigned" and len(a["updates"]) > 5
        assert all(u["t_update"] <= v["t_update"] for u, v in zip(a["updates"], a["updates"][1:]))
        assert all(abs(u["t"][0] - u["t_update"]) < 1e-9 for u in a["updates"])
    for k in (4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15):
        assert list(run_dir.glob(f"fig{k:02d}_*.png")), f"Fig. {k} missing"


def test_report_is_self_contained(run_dir):
    page = (run_dir / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*['"]?(https?:)?//""", page)
    assert "Table 2" in page and "Table 3" in page and page.count("data:image/png;base64,") >= 10


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("PARASWARM_REQUIRE_CHROMIUM"):
        pytest.fail("Chromium is required here (PARASWARM_REQUIRE_CHROMIUM) but not installed: apt-get install chromium")
    pytest.skip("Chromium not installed (Debian: apt-get install chromium; .ci/run installs it)")


def test_report_renders_in_headless_chromium_without_console_errors(run_dir, tmp_path):
    exe = _chromium()
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
           (run_dir / "report.html").as_uri()]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    dom, log = p.stdout, p.stderr
    consoles = [line for line in log.splitlines() if ":CONSOLE" in line]
    assert not consoles, "console messages:\n" + "\n".join(consoles)
    assert re.search(r"<body[^>]*data-errors=\"0\"", dom), "script errors (or the page did not run)"
    m = re.search(r"<canvas[^>]*id=\"view3d\"[^>]*>", dom)
    assert m and 'data-drawn="1"' in m.group(0), "the 3-D view was not drawn"
    assert int(re.search(r'data-segments="(\d+)"', m.group(0)).group(1)) > 100
