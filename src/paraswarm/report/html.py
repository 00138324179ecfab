"""``report.html``: one self-contained page (no external URL) for a coordinated run.

It holds an interactive 3-D view of the flight (a small canvas viewer written here:
drag to rotate, wheel to zoom, double-click to reset), the Table 2 and Table 3
equivalents, the landing and separation results, the solve times and every figure
(PNG, inlined). Script errors are counted into ``body[data-errors]`` and the viewer
marks its canvas ``data-drawn="1"`` once drawn, so a headless browser can check both.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from ..jsonutil import clean_json

__all__ = ["write_report"]

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #bbb;padding:.2em .5em;
text-align:right}th{background:#f0f0f0}td.l,th.l{text-align:left}.asg{font-weight:bold;background:#e6f2ff}
figure{margin:1em 0}figure img{max-width:100%}figcaption{font-size:.85em;color:#555}
#view3d{border:1px solid #999;cursor:grab;background:#fff}.note{color:#555;font-size:.9em}
"""

_JS = r"""
(function(){
  const data = JSON.parse(document.getElementById('flight-data').textContent);
  const cv = document.getElementById('view3d'); const ctx = cv.getContext('2d');
  const colors = ['#1f77b4','#ff7f0e','#2ca02c','#d62728','#9467bd','#8c564b','#e377c2','#7f7f7f',
                  '#bcbd22','#17becf'];
  let yaw = -0.9, pitch = 0.45, zoom = 1.0;
  const all = []; data.tracks.forEach(tr => tr.p.forEach(p => all.push(p)));
  data.points.forEach(p => all.push([p[0], p[1], 0]));
  const lo = [0,1,2].map(k => Math.min(...all.map(p => p[k])));
  const hi = [0,1,2].map(k => Math.max(...all.map(p => p[k])));
  const c = lo.map((v,k) => (v + hi[k]) / 2);
  const span = Math.max(hi[0]-lo[0], hi[1]-lo[1], hi[2]-lo[2], 1);
  function proj(p){
    const x = p[0]-c[0], y = p[1]-c[1], z = p[2]-c[2];
    const xr = Math.cos(yaw)*x - Math.sin(yaw)*y, yr = Math.sin(yaw)*x + Math.cos(yaw)*y;
    const sy = Math.cos(pitch)*z - Math.sin(pitch)*yr;
    const s = zoom * 0.8 * Math.min(cv.width, cv.height) / span;
    return [cv.width/2 + s*xr, cv.height/2 - s*sy];
  }
  function draw(){
    ctx.clearRect(0,0,cv.width,cv.height);
    ctx.strokeStyle = '#999'; ctx.setLineDash([4,4]); ctx.beginPath();
    for (let k = 0; k <= 120; k++){ const a = 2*Math.PI*k/120;
      const q = proj([data.center[0]+data.radius*Math.cos(a), data.center[1]+data.radius*Math.sin(a), 0]);
      k ? ctx.lineTo(q[0],q[1]) : ctx.moveTo(q[0],q[1]); }
    ctx.stroke(); ctx.setLineDash([]);
    let segs = 0;
    data.tracks.forEach((tr, i) => {
      ctx.strokeStyle = colors[i % colors.length]; ctx.lineWidth = 1.5; ctx.beginPath();
      tr.p.forEach((p, k) => { const q = proj(p); k ? ctx.lineTo(q[0],q[1]) : ctx.moveTo(q[0],q[1]); segs++; });
      ctx.stroke();
      const e = proj(tr.p[tr.p.length-1]); ctx.fillStyle = ctx.strokeStyle; ctx.fillRect(e[0]-3,e[1]-3,6,6);
      const s = proj(tr.p[0]); ctx.fillText(String(tr.id), s[0]+4, s[1]-4);
    });
    ctx.fillStyle = '#000';
    data.points.forEach(p => { const q = proj([p[0],p[1],0]); ctx.beginPath();
      ctx.moveTo(q[0],q[1]-5); ctx.lineTo(q[0]-4,q[1]+3); ctx.lineTo(q[0]+4,q[1]+3); ctx.fill(); });
    cv.dataset.drawn = segs > 0 ? '1' : '0'; cv.dataset.segments = String(segs);
  }
  let drag = null;
  cv.addEventListener('mousedown', e => { drag = [e.clientX, e.clientY, yaw, pitch]; });
  window.addEventListener('mouseup', () => { drag = null; });
  window.addEventListener('mousemove', e => { if (!drag) return;
    yaw = drag[2] + (e.clientX - drag[0]) * 0.01;
    pitch = Math.max(-1.5, Math.min(1.5, drag[3] + (e.clientY - drag[1]) * 0.01)); draw(); });
  cv.addEventListener('wheel', e => { e.preventDefault(); zoom *= e.deltaY < 0 ? 1.1 : 1/1.1; draw(); },
                      {passive: false});
  cv.addEventListener('dblclick', () => { yaw = -0.9; pitch = 0.45; zoom = 1; draw(); });
  draw();
})();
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


def _flight_data(res, sc, rows: np.ndarray) -> dict:
    tracks = []
    for i in np.unique(rows[:, 1]).astype(int):
        r = rows[rows[:, 1] == i]
        keep = np.r_[np.flatnonzero(np.diff(np.floor(r[:, 0])) > 0), len(r) - 1]  # ~1 Hz and the touchdown
        tracks.append({"id": int(i), "p": np.round(r[keep][:, 2:5], 1).tolist()})
    return {"tracks": tracks, "points": res.landing_points.tolist(), "center": list(sc.landing.center),
            "radius": sc.landing.area_radius}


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
    parts.append("<h2>Interactive 3-D flight</h2><p class='note'>Drag to rotate, wheel to zoom, double-click to "
                 "reset. Squares: touchdowns; triangles: landing points; dashed: landing area.</p>"
                 "<canvas id='view3d' width='900' height='600'></canvas>")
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
    flight = json.dumps(clean_json(_flight_data(res, sc, rows))) if len(rows) else \
        json.dumps({"tracks": [], "points": [], "center": [0, 0], "radius": 0})
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>paraswarm run</title>"
            f"<style>{_CSS}</style></head><body>{_GUARD}{''.join(parts)}"
            f"<script type='application/json' id='flight-data'>{flight}</script>"
            f"<script>{_JS}</script></body></html>")
    tmp = path.with_suffix(".html.part")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
