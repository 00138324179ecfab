"""A campaign's statistics and page, rebuilt from what is stored: ``stats.json`` and the
self-contained ``campaign.html`` (Plotly, its JavaScript embedded once; no network)."""

from __future__ import annotations

import html
import json
import math
import os
from pathlib import Path

import numpy as np

from ..jsonutil import clean_json
from .engine import ResultStore
from .stats import RADII_M, campaign_stats

__all__ = ["build_report", "code_versions", "failures", "program_text", "read_manifest"]


def read_manifest(out: "str | Path") -> dict:
    """The campaign directory's ``manifest.json``.

    Raises
    ------
    FileNotFoundError
        ``out`` holds no campaign (no manifest).
    """
    path = Path(out) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{out}: no campaign here (no manifest.json); run paraswarm campaign run first")
    return json.loads(path.read_text(encoding="utf-8"))


def build_report(out: "str | Path") -> dict:
    """Rebuild ``stats.json`` and ``campaign.html`` in ``out`` from its stored parts.

    Returns
    -------
    dict
        The statistics written to ``stats.json``.
    """
    out = Path(out)
    manifest = read_manifest(out)
    stored, stored_landings = ResultStore(out).read()
    planned = set(manifest["run_ids"])
    runs = [r for r in stored if r["run_id"] in planned]
    landings = [x for x in stored_landings if x["run_id"] in planned]
    variants = [v["name"] for v in manifest["variants"]]
    stats = {"name": manifest["name"], "engine": manifest["engine"], "program": manifest.get("program", {}),
             "n_runs_planned": len(manifest["run_ids"]), "n_runs_stored": len(runs),
             "n_runs_not_counted": len(stored) - len(runs), "code_versions": code_versions(stored, planned),
             "seeds": manifest["seeds"], "only": manifest.get("only"),
             "groups": campaign_stats(runs, landings, variants), "failures": failures(runs)}
    tmp = out / ".stats.json.tmp"
    tmp.write_text(json.dumps(clean_json(stats), indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, out / "stats.json")
    page = _page(stats, runs, landings, variants)
    tmp = out / ".campaign.html.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, out / "campaign.html")
    return stats


def code_versions(runs: list[dict], planned: "set[str] | None" = None) -> list[dict]:
    """The programs that flew the stored ``runs``: per program (the package's code hash,
    ``"unrecorded"`` for rows without one, with the Python, CasADi and NumPy versions) its
    git commit(s), whether any was dirty, its runs, and how many of them are ``planned``
    (of the campaign as last run). More than one entry means the directory holds runs of
    more than one program."""
    out: dict[tuple, dict] = {}
    for r in runs:
        key = (r.get("code_hash") or "unrecorded", *(r.get(f"{k}_version") or "" for k in _LIBRARIES))
        v = out.setdefault(key, {"code_hash": key[0], **{f"{k}_version": x for k, x in zip(_LIBRARIES, key[1:])},
                                 "git_commits": [], "git_dirty": False, "runs": 0, "counted": 0})
        if r.get("git_commit") and r["git_commit"] not in v["git_commits"]:
            v["git_commits"].append(r["git_commit"])
        v["git_dirty"] = v["git_dirty"] or bool(r.get("git_dirty"))
        v["runs"] += 1
        v["counted"] += planned is None or r["run_id"] in planned
    return sorted(out.values(), key=lambda v: -v["runs"])


#: The libraries whose versions tell two programs apart beside the package's own code.
_LIBRARIES = ("python", "casadi", "numpy")


def failures(runs: list[dict]) -> dict:
    """The failed runs per scenario and variant: ``{scenario: {variant: [{seed, attempts,
    error}, ...]}}`` (the flights that raised; runs the engine lost are never stored)."""
    out: dict = {}
    for r in runs:
        if r["status"] == "failed":
            out.setdefault(r["scenario"], {}).setdefault(r["variant"], []).append(
                {"seed": r["seed"], "attempts": r["attempts"], "error": r["error"] or ""})
    return out


# ---------------------------------------------------------------------------- the page
_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.85em}td,th{border:1px solid #bbb;padding:.2em .45em;
text-align:right}th{background:#f0f0f0}td.l,th.l{text-align:left}.note{color:#555;font-size:.9em}
"""

_GUARD = ("<script>document.body.dataset.errors='0';window.addEventListener('error',function(){"
          "document.body.dataset.errors=String(Number(document.body.dataset.errors)+1);});</script>")


def _fmt(v, nd: int = 1) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return html.escape(str(v))


def _table(stats: dict) -> str:
    head = ["scenario", "variant", "runs", "failed", "landings", "CEP50 m", "CEP90 m", "P99 m", "max m", "mean m",
            *(f"&le;{r} m" for r in RADII_M), "unsafe runs", "unsafe rate [95 % CI]", "min sep P1 m", "min sep m",
            "RTF median", "RTF min"]
    rows = []
    for sc, per in stats["groups"].items():
        for v, g in per.items():
            lo, hi = g["violation_rate_ci95"]
            cells = [sc, v, g["n_runs"], g["n_failed"], g["n_landings"], _fmt(g["cep50_m"]), _fmt(g["cep90_m"]),
                     _fmt(g["p99_m"]), _fmt(g["max_m"]), _fmt(g["mean_m"]),
                     *(_fmt(100 * g[f"within_{r}m"], 0) + " %" if math.isfinite(g[f"within_{r}m"]) else "-"
                       for r in RADII_M),
                     g["violation_runs"], f"{_fmt(g['violation_rate'], 3)} [{_fmt(lo, 3)}, {_fmt(hi, 3)}]",
                     _fmt(g["min_separation_p01_m"]), _fmt(g["min_separation_min_m"]), _fmt(g["rtf_median"]),
                     _fmt(g["rtf_min"])]
            rows.append("<tr>" + "".join(f"<td{' class=l' if k < 2 else ''}>{c}</td>" for k, c in enumerate(cells))
                        + "</tr>")
    return ("<table id='stats'><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(rows)
            + "</table>")


def _paired(stats: dict, base: str) -> str:
    rows = []
    for sc, per in stats["groups"].items():
        for v, g in per.items():
            for key, d in g.get("vs_" + base, {}).items():
                lo, hi = d["ci95"]
                rows.append(f"<tr><td class=l>{html.escape(sc)}</td><td class=l>{html.escape(v)} &minus; "
                            f"{html.escape(base)}</td><td class=l>{key}</td><td>{d['n_pairs']}</td>"
                            f"<td>{_fmt(d['mean'], 2)}</td><td>[{_fmt(lo, 2)}, {_fmt(hi, 2)}]</td></tr>")
    if not rows:
        return ""
    return ("<h2>Variants against the first, paired by seed</h2><table id='paired'><tr><th class=l>scenario</th>"
            "<th class=l>difference</th><th class=l>per-run metric</th><th>pairs</th><th>mean</th>"
            "<th>95 % bootstrap interval</th></tr>" + "".join(rows) + "</table>")


def _figures(stats: dict, runs: list[dict], landings: list[dict], variants: list[str]) -> list[tuple[str, object]]:
    import plotly.graph_objects as go

    figs = []
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
    for sc in stats["groups"]:
        cdf, scatter, sep, rtf = go.Figure(), go.Figure(), go.Figure(), go.Figure()
        d_s = next((r["d_s"] for r in runs if r["scenario"] == sc and math.isfinite(r["d_s"] or math.nan)), None)
        for k, v in enumerate(variants):
            col = colors[k % len(colors)]
            ls = [x for x in landings if x["scenario"] == sc and x["variant"] == v]
            rs = [r for r in runs if r["scenario"] == sc and r["variant"] == v and r["status"] == "ok"]
            if not rs:
                continue
            miss = np.sort([x["landing_error_m"] for x in ls if math.isfinite(x["landing_error_m"])])
            cdf.add_trace(go.Scatter(x=miss, y=np.arange(1, miss.size + 1) / max(miss.size, 1), mode="lines",
                                     name=v, line={"color": col, "shape": "hv"},
                                     hovertemplate="%{x:.1f} m: %{y:.1%} within<extra>" + html.escape(v)
                                     + "</extra>"))
            scatter.add_trace(go.Scatter(
                x=[x["error_along_wind_m"] for x in ls], y=[x["error_across_wind_m"] for x in ls], mode="markers",
                name=v, marker={"color": col, "size": 5, "opacity": 0.6},
                customdata=[[x["seed"], x["parafoil"]] for x in ls],
                hovertemplate="seed %{customdata[0]}, parafoil %{customdata[1]}<br>along %{x:.1f} m, "
                              "across %{y:.1f} m<extra>" + html.escape(v) + "</extra>"))
            g = stats["groups"][sc][v]
            a = np.linspace(0, 2 * np.pi, 121)
            for key, dash in (("cep50_m", "solid"), ("cep90_m", "dash")):
                r = g[key]
                if math.isfinite(r):
                    scatter.add_trace(go.Scatter(x=r * np.cos(a), y=r * np.sin(a), mode="lines",
                                                 name=f"{v} {key[:5].upper()} {r:.1f} m", legendgroup=v,
                                                 line={"color": col, "dash": dash, "width": 1}, hoverinfo="name"))
            seps = [r["min_separation_m"] for r in rs if math.isfinite(r["min_separation_m"])]
            if seps:
                sep.add_trace(go.Histogram(x=seps, name=v, marker={"color": col}, opacity=0.6, nbinsx=40))
            rtf.add_trace(go.Box(y=[r["real_time_factor"] for r in rs], name=v, marker={"color": col},
                                 boxpoints="all", jitter=0.4, customdata=[r["seed"] for r in rs],
                                 hovertemplate="seed %{customdata}: %{y:.1f}x<extra></extra>"))
        cdf.update_layout(title=f"{sc}: landing error, cumulative share", xaxis_title="landing error (m)",
                          yaxis_title="share of landings", yaxis_tickformat=".0%")
        scatter.update_layout(title=f"{sc}: touchdowns relative to their points, CEP50 / CEP90 circles",
                              xaxis_title="along the wind (m)", yaxis_title="across the wind (m)",
                              yaxis_scaleanchor="x")
        if d_s is not None:
            sep.add_vline(x=d_s, line_dash="dash", line_color="red", annotation_text=f"d_s = {d_s:g} m")
        sep.update_layout(title=f"{sc}: minimum separation per run", xaxis_title="minimum separation (m)",
                          yaxis_title="runs", barmode="overlay")
        rtf.update_layout(title=f"{sc}: real-time factor per run", yaxis_title="flight time / wall time")
        figs += [(f"{sc}-cdf", cdf), (f"{sc}-touchdowns", scatter)]
        if sep.data:  # no pairs when one parafoil flies
            figs.append((f"{sc}-separation", sep))
        figs.append((f"{sc}-rtf", rtf))
    return figs


def _page(stats: dict, runs: list[dict], landings: list[dict], variants: list[str]) -> str:
    from plotly.offline import get_plotlyjs

    fails = "".join(f"<tr><td class=l>{html.escape(sc)}</td><td class=l>{html.escape(v)}</td><td>{f['seed']}</td>"
                    f"<td class=l>{html.escape(f['error'])}</td></tr>"
                    for sc, per in stats["failures"].items() for v, rows in per.items() for f in rows)
    divs = []
    for k, (name, fig) in enumerate(_figures(stats, runs, landings, variants)):
        divs.append(f"<div class='plot' id='plot-{k}' data-name='{html.escape(name)}'></div><script>"
                    f"(function(f){{Plotly.newPlot('plot-{k}', f.data, f.layout, {{responsive: true}}).then("
                    f"function(d){{d.dataset.drawn = '1';}});}})({fig.to_json()});</script>")
    engine = stats["engine"]
    return "\n".join([
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>paraswarm campaign {html.escape(stats['name'])}</title><style>{_CSS}</style>",
        f"<script id='plotly-js'>{get_plotlyjs()}</script></head><body>", _GUARD,
        f"<h1>Campaign {html.escape(stats['name'])}</h1>",
        f"<p class=note>{stats['n_runs_stored']} of {stats['n_runs_planned']} runs stored; seeds "
        f"{_seed_text(stats['seeds'])}; engine {html.escape(engine['name'])} {html.escape(engine['version'])}, "
        f"{engine['workers']} workers ({html.escape(str(engine.get('address', 'local')))}); paraswarm "
        f"{html.escape(engine.get('paraswarm', ''))}. CEP50 is the median landing error (circular error probable), "
        "CEP90 and P99 its 90th and 99th percentiles; an unsafe run has a pair within d_s; its rate's interval "
        "is Wilson's.</p>",
        _provenance(stats),
        "<h2>Statistics per scenario and variant</h2>", _table(stats), _paired(stats, variants[0]),
        ("<h2>Failed runs</h2><table id='failed'><tr><th class=l>scenario</th><th class=l>variant</th><th>seed</th>"
         "<th class=l>error</th></tr>" + fails + "</table>") if fails else "",
        "<h2>Figures</h2>", *divs,
        "</body></html>"])


def _provenance(stats: dict) -> str:
    p = stats.get("program") or {}
    text = ""
    if p:
        dirty = " with uncommitted changes" if p.get("git_dirty") else ""
        text = (f"<p class=note id='program'>Program: paraswarm source {html.escape(p.get('code_hash', ''))}, git "
                f"commit {html.escape(p.get('git_commit') or 'unknown')}{dirty}; Python "
                f"{html.escape(p.get('python_version', ''))}, CasADi {html.escape(p.get('casadi_version', ''))}, "
                f"NumPy {html.escape(p.get('numpy_version', ''))}, Ray {html.escape(p.get('ray_version', ''))}.</p>")
    versions = stats.get("code_versions", [])
    if len(versions) > 1:
        items = "; ".join(f"{html.escape(program_text(v))}: {v['runs']} runs" for v in versions)
        text += (f"<p class=note id='mixed'><b>This directory holds runs of {len(versions)} programs</b>: "
                 f"{items}. Only the {stats['n_runs_stored']} runs of the campaign as last run are counted.</p>")
    return text


def program_text(v: dict) -> str:
    """One entry of :func:`code_versions` in words."""
    commits = ", ".join(c[:10] for c in v["git_commits"]) or "no commit"
    libs = ", ".join(f"{k} {v[f'{k}_version']}" for k in _LIBRARIES if v.get(f"{k}_version"))
    return f"{v['code_hash']} ({commits}{', dirty' if v['git_dirty'] else ''}{'; ' + libs if libs else ''})"


def _seed_text(seeds) -> str:
    s = list(seeds)
    if s and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}-{s[-1]} ({len(s)})"
    return ", ".join(map(str, s))
