"""`paraswarm run`: the fixed summary keys, the files, the figures and report.html in Chromium."""

from __future__ import annotations

import json
import re
import subprocess
import traceback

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
    why = "".join(traceback.format_exception(*res.exc_info)) if res.exc_info and res.exit_code else ""
    assert res.exit_code == 0, res.output[-3000:] + why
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


def test_run_writes_the_registry_figures_and_lists_them(run_dir):
    from paraswarm.report.figures import RUN_FIGURES

    drawn = {f.filename for f in RUN_FIGURES if f.key != "fig9"}  # a default run solves no centralized baseline
    assert {p.name for p in run_dir.glob("*.png")} == drawn
    assert drawn <= set(json.loads((run_dir / "summary.json").read_text())["files"])


def test_report_is_self_contained(run_dir):
    page = (run_dir / "report.html").read_text()
    library = re.search(r"<script id='plotly-js'>.*?</script>", page, re.S)
    assert library, "Plotly's JavaScript is embedded"
    page = page.replace(library.group(0), "")  # the library's own code mentions its web site; it loads nothing
    assert "<script src" not in page and "<link" not in page
    assert not re.search(r"""(src|href)\s*=\s*['"]?(https?:)?//""", page)
    assert "Table 2" in page and "Table 3" in page and page.count("data:image/png;base64,") >= 10


def test_report_renders_in_headless_chromium_without_console_errors(run_dir, chromium, tmp_path):
    exe = chromium
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--enable-logging=stderr",
           "--v=0", f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=8000", "--dump-dom",
           (run_dir / "report.html").as_uri()]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    dom, log = p.stdout, p.stderr
    # the page's own console output; the browser's notes on its software WebGL and canvas readbacks are not
    browser = ("GL Driver Message", "WebGL", "Canvas2D: Multiple readback")
    consoles = [line for line in log.splitlines() if ":CONSOLE" in line and not any(b in line for b in browser)]
    assert not consoles, "console messages:\n" + "\n".join(consoles)
    assert re.search(r"<body[^>]*data-errors=\"0\"", dom), "script errors (or the page did not run)"
    m = re.search(r"<div[^>]*id=\"view3d\"[^>]*>", dom)
    assert m and 'data-drawn="1"' in m.group(0), "the 3-D view was not drawn"
    assert int(re.search(r'data-points="(\d+)"', m.group(0)).group(1)) > 100
    assert dom.count("class=\"scatter3d\"") + dom.count("gl-container") >= 1  # Plotly's WebGL scene


def test_report_flight_view_carries_every_track_with_units(run_dir):
    """The 3-D view's figure: one track per flown parafoil with its 1 Hz samples, the
    landing points, the area; axes in m; hover names parafoil, time and altitude."""
    page = (run_dir / "report.html").read_text()
    fig = json.loads(re.search(r"Plotly\.newPlot\('view3d', f\.data, f\.layout, \{responsive: true\}\)"
                                r"\.then\(function\(d\)\{d\.dataset\.drawn = '1';\}\);\}\)\((\{.*?\})\);</script>",
                                page, re.S).group(1))
    tracks = [t for t in fig["data"] if t.get("name", "").startswith("parafoil ")]
    names = {t.get("name") for t in fig["data"]}
    assert len(tracks) == 6
    assert all("t = %{customdata" in t["hovertemplate"] and "h = %{z" in t["hovertemplate"] for t in tracks)
    scene = fig["layout"]["scene"]
    assert all("(m" in scene[f"{a}axis"]["title"]["text"] for a in "xyz")
    assert names >= {"landing points", "landing area"}
