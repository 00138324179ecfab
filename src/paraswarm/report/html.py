"""``report.html``: one self-contained page (no external URL) for a coordinated run.

It holds an interactive 3-D view of the flight (Plotly, its JavaScript embedded: rotate,
zoom, hover for parafoil, time and altitude, legend entries toggle the tracks), the
Table 2 and Table 3 equivalents, the landing and separation results, the solve times and
every figure (PNG, inlined). Script errors are counted into ``body[data-errors]`` and the
3-D view marks its element ``data-drawn="1"`` (and ``data-points``, the samples drawn)
once Plotly has drawn it, so a headless browser can check both.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np


__all__ = ["write_report"]

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #bbb;padding:.2em .5em;
text-align:right}th{background:#f0f0f0}td.l,th.l{text-align:left}.asg{font-weight:bold;background:#e6f2ff}
figure{margin:1em 0}figure img{max-width:100%}figcaption{font-size:.85em;color:#555}
#view3d{border:1px solid #ccc;width:100%;height:640px}.note{color:#555;font-size:.9em}
"""



_GUARD = ("<script>document.body.dataset.errors='0';window.addEventListener('error',function(){"
          "document.body.dataset.errors=String(Number(document.body.dataset.errors)+1);});</script>")


def _fmt(v, nd=2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not np.isfinite(v):
            return "-"
        return f"{v:.{nd}f}"
    return html.escape(str(v))


def _table(head, rows, cls=None) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    body = []
    for k, r in enumerate(rows):
        cells = []
        for j, v in enumerate(r):
            c = cls[k][j] if cls else ""
            cells.append(f"<td class='{c}'>{v}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{h}</tr>{''.join(body)}</table>"


_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")


def flight_figure(res, sc, rows: np.ndarray):
    """The interactive 3-D flight: each parafoil's track at about 1 Hz (hover: parafoil,
    time, position, altitude), its touchdown, the landing points and the landing area,
    axes in m. Returns a Plotly figure and the number of track samples drawn."""
    import plotly.graph_objects as go

    fig = go.Figure()
    n = 0
    z_f = sc.landing.altitude
    for k, i in enumerate(np.unique(rows[:, 1]).astype(int) if len(rows) else []):
        r = rows[rows[:, 1] == i]
        keep = np.r_[np.flatnonzero(np.diff(np.floor(r[:, 0])) > 0), len(r) - 1]  # ~1 Hz and the touchdown
        t, x, y, h = r[keep, 0], r[keep, 2], r[keep, 3], r[keep, 4]
        n += len(t)
        col = _COLORS[k % len(_COLORS)]
        fig.add_trace(go.Scatter3d(x=x, y=y, z=h, mode="lines", name=f"parafoil {i}", legendgroup=str(i),
                                   line={"color": col, "width": 4}, customdata=t,
                                   hovertemplate=f"parafoil {i}<br>t = %{{customdata:.1f}} s<br>x = %{{x:.0f}} m, "
                                                 "y = %{y:.0f} m<br>h = %{z:.0f} m<extra></extra>"))
        fig.add_trace(go.Scatter3d(x=x[-1:], y=y[-1:], z=h[-1:], mode="markers", legendgroup=str(i),
                                   showlegend=False, marker={"color": col, "size": 4, "symbol": "square"},
                                   hovertemplate=f"parafoil {i} touchdown<br>t = {t[-1]:.1f} s<extra></extra>"))
    pts = res.landing_points
    if len(pts):
        fig.add_trace(go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=np.full(len(pts), z_f), mode="markers",
                                   name="landing points", marker={"color": "black", "size": 4, "symbol": "diamond"},
                                   text=[f"LP {k + 1}" for k in range(len(pts))],
                                   hovertemplate="%{text}: (%{x:.0f}, %{y:.0f}) m<extra></extra>"))
    a = np.linspace(0.0, 2 * np.pi, 121)
    cx, cy = sc.landing.center
    fig.add_trace(go.Scatter3d(x=cx + sc.landing.area_radius * np.cos(a), y=cy + sc.landing.area_radius * np.sin(a),
                               z=np.full(a.size, z_f), mode="lines", name="landing area",
                               line={"color": "#999", "dash": "dash"}, hoverinfo="name"))
    fig.update_layout(scene={"xaxis_title": "x (m, along the wind)", "yaxis_title": "y (m)",
                             "zaxis_title": "h (m)", "aspectmode": "data"},
                      margin={"l": 0, "r": 0, "t": 30, "b": 0}, legend={"itemclick": "toggle"})
    return fig, n


def write_report(path: "str | Path", res, sc, summary: dict, rows: np.ndarray, figures: dict) -> None:
    """Write the self-contained report page of a run."""
    path = Path(path)
    out = path.parent
    plan = res.plan
    parts = [f"<h1>paraswarm run: {html.escape(res.scenario)} (seed {res.seed})</h1>"]
    if not res.complete:
        parts.append("<p class='note'><b>Incomplete run</b> (interrupted): the results cover the flight so far.</p>")
    ts = summary["timing_s"]
    parts.append("<h2>Results</h2>" + _table(["quantity", "value"], [
        ["parafoils (flown)", f"{res.n} ({len(res.flown)})"],
        ["max / mean landing error [m]", f"{_fmt(summary['max_landing_error_m'])} / "
                                         f"{_fmt(summary['mean_landing_error_m'])}"],
        ["max distance to area centre [m]", _fmt(summary["max_distance_to_center_m"])],
        ["min separation over the flight [m]", f"{_fmt(summary['min_separation_m'])} (pair "
                                              f"{_fmt(summary['min_separation_pair'])})"],
        ["pairs within d_s = " + _fmt(res.d_s, 0) + " m", _fmt(summary["separation_violations"] or "none")],
        ["solver failures", _fmt(summary["solver_failures"])],
        ["wall time [s] / real-time factor", f"{_fmt(summary['wall_time_s'])} / {_fmt(summary['real_time_factor'], 1)}"],
    ], [["l", ""]] * 7))
    fig3d, n3d = flight_figure(res, sc, rows)
    parts.append("<h2>Interactive 3-D flight</h2><p class='note'>Drag to rotate, scroll to zoom, hover for the "
                 "parafoil, time and altitude; click a legend entry to hide or show it. Squares: touchdowns; "
                 "diamonds: landing points; dashed: landing area.</p>"
                 f"<div id='view3d' data-points='{n3d}'></div><script>(function(f){{Plotly.newPlot('view3d', "
                 "f.data, f.layout, {responsive: true}).then(function(d){d.dataset.drawn = '1';});})("
                 f"{fig3d.to_json()});</script>")
    if plan is not None:
        R = plan.cost_matrix
        m = R.shape[1]
        rws, cls = [], []
        for i in range(R.shape[0]):
            rws.append([str(i + 1)] + [_fmt(float(R[i, k]) * 100, 2) for k in range(m)])
            cls.append(["l"] + ["asg" if plan.assignment[i] == k else "" for k in range(m)])
        parts.append("<h2>Table 2: landing-point costs (control energy x 100, sensitivity estimate) and the "
                     "assignment (highlighted)</h2>" + _table(["parafoil"] + [f"LP {k + 1}" for k in range(m)],
                                                               rws, cls))
        seq = plan.sequential_result
        t3 = [["sequential (proposed)", _fmt(plan.sequential_time_s, 3),
               _fmt(seq.conflicts_after.min_separation_m if seq is not None else None),
               _fmt(float(sum(plan.sequential_costs)) * 100 if plan.sequential_costs else None)]]
        ci = plan.centralized_info
        if ci:
            t3.append(["centralized (eq. 8)" + ("" if ci.get("success") else " - failed: " + str(ci.get("status"))),
                       _fmt(ci.get("time_s"), 3), _fmt(ci.get("min_separation_m")),
                       _fmt(ci.get("total_control_energy", float("nan")) * 100)])
        parts.append("<h2>Table 3: trajectory planning frameworks at t<sub>0</sub></h2>" + _table(
            ["framework", "time [s]", "min distance [m]", "control energy x 100"], t3, [["l", "", "", ""]] * len(t3)))
        if not ci:
            parts.append("<p class='note'>The centralized baseline was not solved in this run "
                         "(<code>--compare-centralized</code> or <code>--method centralized</code>).</p>")
    per = []
    for k, a in enumerate(res.flown):
        rep = next((r for r in res.reports if r.agent == a), None)
        per.append([str(a + 1), str(res.assignment[a] + 1) if res.assignment else "-",
                    _fmt(float(res.touchdown_time_s[k]), 1), _fmt(float(res.landing_error_m[k])),
                    _fmt(float(np.median(rep.nmpc_times_s)) * 1e3 if rep and rep.nmpc_times_s else None),
                    _fmt(max(rep.nmpc_times_s) * 1e3 if rep and rep.nmpc_times_s else None),
                    _fmt(max(rep.guidance_times_s) * 1e3 if rep and rep.guidance_times_s else None)])
    parts.append("<h2>Per parafoil</h2>" + _table(["parafoil", "point", "touchdown [s]", "landing error [m]",
                                                   "NMPC median [ms]", "NMPC max [ms]", "guidance max [ms]"], per))
    parts.append("<h2>Solve times [ms]</h2>" + _table(["solve", "value"], [
        [k, _fmt(v * 1e3 if isinstance(v, float) else v, 3)] for k, v in ts.items()], [["l", ""]] * len(ts)))
    comp = summary.get("companions")
    if comp:
        parts.append("<h2>Comparisons (same seed)</h2>" + _table(
            ["run", "max landing error [m]", "mean landing error [m]", "min separation [m]", "pairs within d_s"],
            [["this run", _fmt(summary["max_landing_error_m"]), _fmt(summary["mean_landing_error_m"]),
              _fmt(summary["min_separation_m"]), _fmt(len(summary["separation_violations"]))]] +
            [[name.replace("_", " "), _fmt(c["max_landing_error_m"]), _fmt(c["mean_landing_error_m"]),
              _fmt(c["min_separation_m"]), _fmt(len(c["separation_violations"]))] for name, c in comp.items()],
            [["l", "", "", "", ""]] * (1 + len(comp))))
    parts.append("<h2>Figures</h2>")
    for key in sorted(figures, key=lambda s: int(s[3:])):
        data = base64.b64encode((out / figures[key]).read_bytes()).decode()
        parts.append(f"<figure><img alt='{key}' src='data:image/png;base64,{data}'>"
                     f"<figcaption>{html.escape(figures[key])}</figcaption></figure>")
    from plotly.offline import get_plotlyjs

    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>paraswarm run</title>"
            f"<style>{_CSS}</style><script id='plotly-js'>{get_plotlyjs()}</script></head><body>{_GUARD}{''.join(parts)}"
            "</body></html>")
    tmp = path.with_suffix(".html.part")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
