"""The run report's figure functions and their registry: axes, labels, the data drawn, the files written."""

from __future__ import annotations

import dataclasses
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from paraswarm.report import figures as F
from paraswarm.report.figures import RUN_FIGURES, RunData, run_figures

BY_KEY = {spec.key: spec for spec in RUN_FIGURES}

# --------------------------------------------------------------------------- synthetic inputs
PTS = np.array([[0.0, 0.0], [30.0, 0.0], [0.0, 30.0]])
GROUND = {"landing_points": PTS, "center": (5.0, -5.0), "area_radius": 60.0}


def _path(i: int, n: int = 12) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n + i)
    return np.column_stack([100 * s + 10 * i, 20 * np.sin(3 * s) + i, 500 * (1 - s)])


def _wind_log():
    t = np.arange(50) * 0.5
    wind = np.stack([4.0 + np.sin(t[:, None] + [0.0, 1.0]), np.cos(t[:, None] + [0.0, 2.0]),
                     0.1 * t[:, None] * [1.0, -1.0]], axis=2)
    airborne = np.ones((50, 2), bool)
    airborne[40:, 1] = False
    return {"t": t, "wind": wind, "airborne": airborne, "flown": [0, 3]}


def _series(n: int, scale: float = 1.0):
    t = np.linspace(0.0, 60.0, n)
    return t, scale * (1.5 + np.sin(t / 7.0))


def _synthetic() -> dict:
    pair_t = np.linspace(0.0, 19.0, 20)
    distance = np.vstack([40 + pair_t, 80 - 2 * pair_t, 15 + np.abs(pair_t - 10)])
    distance[2, -3:] = np.nan
    rows = np.vstack([np.column_stack([np.arange(len(p)), np.full(len(p), i + 1), p]) for i, p in
                      ((0, _path(0)), (2, _path(2)))])
    return {
        "fig4": {"positions": np.array([[0.0, 0.0, 600.0], [20.0, 5.0, 610.0], [-10.0, 30.0, 590.0]]), **GROUND},
        "fig5": {**_wind_log(), "mean_wind": (4.0, 0.0, 0.0), "turbulence": "light"},
        "fig6": {"paths": [_path(k) for k in range(3)], "cost_resolved": np.array([[1.0, 2.0, 3.0], [2.0, 1.5, 1.0]]),
                 "cost_sensitivity": np.array([[1.1, 2.1, 2.9], [2.2, 1.4, 1.1]]), **GROUND},
        "fig7": {"agents": [0, 1, 2], "pricing_times_s": [0.010, 0.020, 0.015], "resolve_times_s": [0.2, 0.3, 0.25]},
        "fig8": {"assigned": [_path(i) for i in range(3)], "sequential": [_path(i, 15) for i in range(3)],
                 "t": pair_t, "pairs": [(0, 1), (0, 2), (1, 2)], "distance": distance, "d_s": 10.0, **GROUND},
        "fig9": {"centralized": [_path(i, 9) for i in range(3)], "sequential": [_path(i, 15) for i in range(3)],
                 "t_centralized": pair_t, "closest_centralized": distance.min(axis=0), "t_sequential": pair_t[:-2],
                 "closest_sequential": distance[0, :-2], "d_s": 10.0, **GROUND},
        "fig10": {"corrections": {0: np.column_stack([*_series(5), _series(5, -1.0)[1]]),
                                  2: np.column_stack([*_series(4, 2.0), _series(4, 0.5)[1]])}},
        "fig11": {"miss_with": np.array([[1.0, -2.0], [0.5, 0.5], [-1.5, 1.0]]),
                  "miss_without": np.array([[10.0, -4.0], [6.0, 8.0], [-7.0, 3.0]])},
        "fig12": {"rows": rows, "flown": [0, 2], "assigned_points": PTS[[1, 2]],
                  "touchdown": PTS[[1, 2]] + [[2.0, -1.0], [-3.0, 0.5]], **GROUND},
        "fig13": {"guidance": _series(6, 0.1), "replanning": (np.zeros(0), np.zeros(0)),
                  "correction": _series(4, 0.01), "nmpc": _series(30, 0.02)},
        "fig14": {"t": pair_t, "closest": distance.min(axis=0), "d_s": 10.0, "t_without": pair_t,
                  "closest_without": distance.min(axis=0) - 8.0},
        "fig15": {**_wind_log(), "estimates": {0: np.column_stack([*_series(6, 3.0), _series(6)[1], _series(6)[1]]),
                                               3: np.column_stack([*_series(5, 2.0), _series(5)[1], _series(5)[1]])}},
        "fig16": {"heights": np.linspace(0.0, 600.0, 7), "truth": np.column_stack([np.linspace(2, 5, 7), np.ones(7)]),
                  "forecast": np.column_stack([np.full(7, 3.0), np.zeros(7)]),
                  "samples": {0: np.column_stack([np.linspace(600, 0, 9), np.linspace(4, 2, 9), np.zeros(9)])},
                  "estimates": [(30.0, np.column_stack([np.linspace(0, 600, 4), np.linspace(2.5, 4.5, 4), np.ones(4)])),
                                (90.0, np.column_stack([np.linspace(0, 300, 3), np.full(3, 3.0), np.zeros(3)]))]},
    }


SYNTHETIC = _synthetic()

# --------------------------------------------------------------------------- checks
N_AXES = {"fig4": 1, "fig5": 3, "fig6": 2, "fig7": 1, "fig8": 2, "fig9": 2, "fig10": 2, "fig11": 1, "fig12": 2,
          "fig13": 1, "fig14": 1, "fig15": 2, "fig16": 2}
UNITLESS = {"landing point", "control energy R", "parafoil"}
UNIT = re.compile(r"(\[[^\]]+\]|\(m[^)]*\))$")  # "t [s]", "x (m)"


def _xyz(line):
    return np.column_stack(line.get_data_3d())


def _xy(line):
    return np.column_stack(line.get_data())


def _eq(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=1e-12, equal_nan=True)


def _legend(ax) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def _hline(ax, y: float) -> None:
    assert any(np.allclose(ln.get_ydata(), y) and ln.get_linestyle() == "--" for ln in ax.get_lines()), \
        f"no dashed line at {y}"


def _ground(ax, kw) -> None:
    """The landing points (last scatter) and the landing-area circle (last line) on a 3-D axes."""
    pts = np.column_stack(ax.collections[-1]._offsets3d)
    _eq(pts[:, :2], kw["landing_points"])
    _eq(pts[:, 2], 0.0)
    circle = _xyz(ax.get_lines()[-1])
    _eq(np.hypot(circle[:, 0] - kw["center"][0], circle[:, 1] - kw["center"][1]), kw["area_radius"])
    _eq(circle[:, 2], 0.0)


def _paths(lines, paths) -> None:
    assert len(lines) == len(paths)
    for ln, p in zip(lines, paths):
        _eq(_xyz(ln), p)


def check_fig4(fig, kw):
    ax = fig.axes[0]
    n = len(kw["positions"])
    for i, p in enumerate(kw["positions"]):
        _eq(np.column_stack(ax.collections[i]._offsets3d)[0], p)
    _ground(ax, kw)
    assert _legend(ax)[:n] == [f"parafoil {i + 1}" for i in range(n)]


def check_fig5(fig, kw):
    ok = kw["airborne"]
    for c, ax in enumerate(fig.axes):
        lines = ax.get_lines()
        assert len(lines) == len(kw["flown"])
        for k, ln in enumerate(lines):
            _eq(ln.get_xdata(), kw["t"][ok[:, k]])
            _eq(ln.get_ydata(), kw["wind"][ok[:, k], k, c] - kw["mean_wind"][c])
    assert _legend(fig.axes[0]) == [f"{a + 1}" for a in kw["flown"]]
    assert str(kw["turbulence"]) in fig.axes[0].get_title()


def check_fig6(fig, kw):
    ax, ax2 = fig.axes
    _paths(ax.get_lines()[:-1], kw["paths"])
    _ground(ax, kw)
    lines = ax2.get_lines()
    m = len(kw["landing_points"])
    assert len(lines) == 2 * len(kw["cost_sensitivity"])
    for i in range(len(kw["cost_sensitivity"])):
        _eq(_xy(lines[2 * i]), np.column_stack([np.arange(1, m + 1), kw["cost_resolved"][i]]))
        _eq(_xy(lines[2 * i + 1]), np.column_stack([np.arange(1, m + 1), kw["cost_sensitivity"][i]]))


def check_fig7(fig, kw):
    ax = fig.axes[0]
    heights = [p.get_height() for p in ax.patches]
    _eq(heights, np.concatenate([kw["pricing_times_s"], kw["resolve_times_s"]]) * 1e3)
    assert [t.get_text() for t in ax.get_xticklabels()] == [str(a + 1) for a in kw["agents"]]
    assert ax.get_yscale() == "log"


def check_fig8(fig, kw):
    ax, ax2 = fig.axes
    lines = ax.get_lines()[:-1]
    n = len(kw["assigned"])
    _paths(lines[:n], kw["assigned"])
    assert all(ln.get_linestyle() == ":" for ln in lines[:n])
    if kw["sequential"] is not None:
        _paths(lines[n:], kw["sequential"])
        assert all(ln.get_linestyle() == "-" for ln in lines[n:])
    _ground(ax, kw)
    lines2 = ax2.get_lines()
    assert len(lines2) == len(kw["pairs"]) + 1
    for ln, d in zip(lines2, kw["distance"]):
        _eq(_xy(ln), np.column_stack([kw["t"], d]))
    _hline(ax2, kw["d_s"])
    assert _legend(ax2) == [f"{i + 1}-{j + 1}" for i, j in kw["pairs"]]


def check_fig9(fig, kw):
    ax, ax2 = fig.axes
    lines = ax.get_lines()[:-1]
    n = len(kw["centralized"])
    _paths(lines[:n], kw["centralized"])
    _paths(lines[n:], kw["sequential"])
    _ground(ax, kw)
    a, b = ax2.get_lines()[:2]
    _eq(_xy(a), np.column_stack([kw["t_centralized"], kw["closest_centralized"]]))
    _eq(_xy(b), np.column_stack([kw["t_sequential"], kw["closest_sequential"]]))
    _hline(ax2, kw["d_s"])


def check_fig10(fig, kw):
    top, bottom = fig.axes
    corr = kw["corrections"]
    assert len(top.get_lines()) == len(bottom.get_lines()) == len(corr)
    for (a, c), l1, l2 in zip(corr.items(), top.get_lines(), bottom.get_lines()):
        _eq(_xy(l1), c[:, :2])
        _eq(_xy(l2), c[:, [0, 2]])
    assert _legend(top) == [f"{a + 1}" for a in corr]


def check_fig11(fig, kw):
    ax = fig.axes[0]
    without, with_ = ax.collections
    _eq(without.get_offsets(), kw["miss_without"])
    _eq(with_.get_offsets(), kw["miss_with"])
    worst = [np.nanmax(np.hypot(*kw[k].T)) for k in ("miss_without", "miss_with")]
    assert _legend(ax) == [f"without correction (max {worst[0]:.1f} m)", f"with correction (max {worst[1]:.1f} m)"]


def check_fig12(fig, kw):
    ax, ax2 = fig.axes
    rows = kw["rows"]
    ids = np.unique(rows[:, 1]).astype(int)
    lines = ax.get_lines()[:-1]
    assert len(lines) == len(ids)
    for ln, i in zip(lines, ids):
        _eq(_xyz(ln), rows[rows[:, 1] == i][:, 2:5])
    _ground(ax, kw)
    ap, td = kw["assigned_points"], kw["touchdown"]
    joins = ax2.get_lines()[:-1]
    assert len(joins) == len(kw["flown"])
    for k, ln in enumerate(joins):
        _eq(_xy(ln), np.vstack([ap[k], td[k]]))
    _eq(ax2.collections[0].get_offsets(), kw["landing_points"])
    _eq(np.vstack([c.get_offsets() for c in ax2.collections[1:]]), td)
    assert f"max error {np.nanmax(np.hypot(*(td - ap).T)):.1f} m" in ax2.get_title()


def check_fig13(fig, kw):
    ax = fig.axes[0]
    drawn = [(key, lab) for key, lab, _ in F.SOLVE_SERIES if len(kw[key][1])]
    assert len(ax.collections) == len(drawn)
    for coll, (key, _) in zip(ax.collections, drawn):
        t, v = kw[key]
        _eq(coll.get_offsets(), np.column_stack([t, np.asarray(v) * 1e3]))
    assert _legend(ax) == [lab for _, lab in drawn]
    assert ax.get_yscale() == "log"


def check_fig14(fig, kw):
    ax = fig.axes[0]
    flights = [(t, d) for t, d in ((kw["t"], kw["closest"]), (kw.get("t_without"), kw.get("closest_without")))
               if d is not None]
    lines = ax.get_lines()
    assert len(lines) == len(flights) + 1
    for ln, (t, d) in zip(lines, flights):
        _eq(_xy(ln), np.column_stack([t, d]))
        assert f"(min {np.nanmin(d):.1f} m)" in ln.get_label()
    _hline(ax, kw["d_s"])


def check_fig15(fig, kw):
    flown = list(kw["flown"])
    for c, ax in enumerate(fig.axes):
        lines = ax.get_lines()
        assert len(lines) == 2 * len(kw["estimates"])
        for n, (a, e) in enumerate(kw["estimates"].items()):
            k = flown.index(a)
            air = kw["airborne"][:, k]
            _eq(_xy(lines[2 * n]), np.column_stack([kw["t"][air], kw["wind"][air, k, c]]))
            _eq(_xy(lines[2 * n + 1]), e[:, [0, 1 + c]])
            assert lines[2 * n + 1].get_linestyle() == "--"
    assert _legend(fig.axes[0]) == [f"{a + 1}" for a in kw["estimates"]]


def check_fig16(fig, kw):
    for c, ax in enumerate(fig.axes):
        lines = ax.get_lines()
        ns = len(kw["samples"])
        assert len(lines) == ns + 2 + len(kw["estimates"])
        for n, e in enumerate(kw["samples"].values()):
            _eq(_xy(lines[n]), e[:, [1 + c, 0]])
        _eq(_xy(lines[ns]), np.column_stack([kw["truth"][:, c], kw["heights"]]))
        _eq(_xy(lines[ns + 1]), np.column_stack([kw["forecast"][:, c], kw["heights"]]))
        for n, (_, est) in enumerate(kw["estimates"]):
            _eq(_xy(lines[ns + 2 + n]), est[:, [1 + c, 0]])
    assert _legend(fig.axes[0]) == ([f"{a + 1}" for a in kw["samples"]] + ["truth mean", "forecast"]
                                    + [f"estimate at {t:.0f} s" for t, _ in kw["estimates"]])


CHECKS = {key: globals()[f"check_{key}"] for key in BY_KEY}


def _labelled(fig) -> None:
    """Every axis labelled, with its unit unless it has none; stacked axes share the bottom's time label."""
    for ax in fig.axes:
        names = ["x", "y", "z"] if hasattr(ax, "get_zlabel") else ["x", "y"]
        shared_x = len(ax.get_shared_x_axes().get_siblings(ax)) > 1
        for name in names:
            label = getattr(ax, f"get_{name}label")()
            if name == "x" and shared_x and not ax.get_subplotspec().is_last_row():
                assert label == "", "an upper stacked axes repeats the time label"
                continue
            assert label, f"unlabelled {name} axis"
            assert label in UNITLESS or UNIT.search(label), f"{label!r} has no unit"


def _check(spec, fig, kw) -> None:
    n = int(spec.key[3:])
    assert isinstance(fig, Figure)
    assert len(fig.axes) == N_AXES[spec.key]
    assert f"Fig. {n}" in fig.axes[0].get_title()
    _labelled(fig)
    CHECKS[spec.key](fig, kw)


# --------------------------------------------------------------------------- the registry
def test_registry_keys_files_and_docstrings():
    keys = [s.key for s in RUN_FIGURES]
    assert keys == [f"fig{n}" for n in range(4, 17)]
    assert set(SYNTHETIC) == set(CHECKS) == set(N_AXES) == set(keys)
    for spec in RUN_FIGURES:
        n = int(spec.key[3:])
        assert re.fullmatch(rf"fig{n:02d}_[a-z_]+\.png", spec.filename)
        assert spec.draw.__name__ == spec.filename[:-4] and spec.draw.__name__ in F.__all__
        doc = spec.draw.__doc__
        assert "Parameters\n    ----------" in doc and "Returns\n    -------" in doc
        first = doc.strip().splitlines()[0]
        if n >= 15:
            assert first.startswith(f"Fig. {n}, beyond the seed paper: ")
        else:
            assert first.startswith(f"Fig. {n} of the seed paper: ")


@pytest.mark.parametrize("spec", RUN_FIGURES, ids=lambda s: s.key)
def test_figure_function_draws_the_data_it_is_given(spec):
    kw = SYNTHETIC[spec.key]
    fig = spec.draw(**kw)
    try:
        _check(spec, fig, kw)
    finally:
        plt.close(fig)


def test_fig14_without_pairs_draws_only_the_safety_distance():
    fig = F.fig14_distances(np.arange(5.0), None, 12.0)
    try:
        assert len(fig.axes[0].get_lines()) == 1 and fig.axes[0].get_legend() is None
        _hline(fig.axes[0], 12.0)
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- a real (one-parafoil) flight
@pytest.fixture(scope="module")
def flight():
    """Parafoil 1 of the paper scenario flown alone with the pricing verified; as its
    centralized plan the sequential one, as its companions itself (every figure drawable)."""
    from paraswarm.loop.coordinated import fly
    from paraswarm.report.outputs import trajectory_rows
    from paraswarm.scenario.io import load_scenario

    sc = load_scenario("paper")
    res = fly(sc, 1, sc.settings.merged({"run.verify_pricing": True}, "test"), only=(0,))
    sim = res.sim
    t, x, u, _ = sim.log.arrays()
    rows = trajectory_rows(t, x, u, sim.touchdown_time, sim.touchdown_state, sim.u)
    rows[:, 1] = np.asarray(res.flown)[rows[:, 1].astype(int) - 1] + 1
    full = dataclasses.replace(res, plan=dataclasses.replace(res.plan, centralized=list(res.plan.sequential)))
    return {"sc": sc, "res": res, "full": full, "rows": rows}


@pytest.mark.parametrize("spec", RUN_FIGURES, ids=lambda s: s.key)
def test_figure_from_a_flight(flight, spec):
    run = RunData(flight["full"], flight["sc"], flight["rows"], {"no_correction": flight["res"],
                                                                 "no_replan": flight["res"]})
    assert spec.available(run)
    kw = spec.inputs(run)
    fig = spec.draw(**kw)
    try:
        _check(spec, fig, kw)
    finally:
        plt.close(fig)


def test_run_figures_writes_exactly_the_registry_files(flight, tmp_path):
    companions = {"no_correction": flight["res"], "no_replan": flight["res"]}
    (tmp_path / "all").mkdir()
    names = run_figures(tmp_path / "all", flight["full"], flight["sc"], flight["rows"], companions)
    assert names == {s.key: s.filename for s in RUN_FIGURES}
    assert sorted(p.name for p in (tmp_path / "all").iterdir()) == sorted(names.values())
    # without the pricing verification, the centralized plan and the companions
    bare = dataclasses.replace(flight["res"], plan=dataclasses.replace(flight["res"].plan, cost_matrix_resolved=None))
    (tmp_path / "bare").mkdir()
    names = run_figures(tmp_path / "bare", bare, flight["sc"], flight["rows"])
    assert list(names) == ["fig4", "fig5", "fig8", "fig10", "fig12", "fig13", "fig14", "fig15", "fig16"]
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == sorted(BY_KEY[k].filename for k in names)
    assert not plt.get_fignums()
