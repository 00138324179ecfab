"""The ``paraswarm`` command line.

Every command that takes a scenario takes a built-in name (``paper``) or a TOML path.
Bad input exits with status 2 and one line naming the file, the field and the fix.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np

from .scenario import BUILTIN_NAMES, ScenarioError, load_scenario, scenario_toml

__all__ = ["main"]


class _FlightBar:
    """A progress bar (tqdm, on standard error) over a flight's simulated time: the
    parafoils airborne, the last solve times, and the ETA from the time to the ground
    at the nominal sink rate (the bar's length grows if the flight outlasts it)."""

    def __init__(self, label: str, sc, flown: int | None = None):
        from tqdm import tqdm

        from .models.trim import kinematic_speeds

        sink = kinematic_speeds(None, sc.vehicle.trim_brake).v_d
        height = float(np.max(sc.initial_states()[:, 2])) - sc.landing.altitude
        tty = sys.stderr.isatty()
        self.bar = tqdm(total=round(max(height / max(sink, 1e-3), 1.0), 1), desc=label, unit="s sim",
                        mininterval=0.2 if tty else 10.0, dynamic_ncols=True, leave=tty,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.0f}/{total:.0f} s "
                                   "[{elapsed}<{remaining}{postfix}]")
        self.n = sc.n if flown is None else flown

    def __call__(self, t: float, airborne: int, info: dict | None = None) -> None:
        info = info or {}
        if t > self.bar.total:
            self.bar.total = round(t * 1.05, 1)
        post = f"airborne {airborne}/{self.n}"
        if "nmpc_max_s" in info:
            post += f", NMPC {info['nmpc_max_s'] * 1e3:.0f} ms"
        if info.get("guidance_max_s") is not None:
            post += f", guidance {info['guidance_max_s'] * 1e3:.0f} ms"
        self.bar.set_postfix_str(post, refresh=False)
        self.bar.update(t - self.bar.n)

    def done(self) -> None:
        self.bar.close()


def _fail(msg: str) -> None:
    click.echo(f"paraswarm: error: {msg}", err=True)
    sys.exit(2)


def _load(name: str):
    try:
        return load_scenario(name)
    except ScenarioError as exc:
        _fail(str(exc))


def _settings_options(fn):
    """``--set`` and ``--settings-from``: the settings tree's command-line boundary."""
    fn = click.option("--settings-from", "settings_from", type=click.Path(dir_okay=False, path_type=Path),
                      default=None, help="Start from the settings tree in this file (a run's summary.json, or "
                                         "TOML as paraswarm settings prints it) instead of the scenario's.")(fn)
    fn = click.option("--set", "assignments", multiple=True, metavar="SECTION.FIELD=VALUE",
                      help="Set one setting (repeatable; later wins; paraswarm settings lists them all), "
                           "e.g. --set nmpc.q_landing=40.")(fn)
    return fn


def _read_settings_file(path: Path):
    """The settings tree stored in ``path``: a summary's ``settings`` (JSON) or TOML sections."""
    import json
    import tomllib

    from .settings import Settings, SettingsError

    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        _fail(f"--settings-from {path}: cannot read the file: {exc}")
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        _fail(f"--settings-from {path}: not {'JSON' if path.suffix == '.json' else 'TOML'}: {exc}")
    if path.suffix == ".json":
        if not isinstance(data, dict) or not isinstance(data.get("settings"), dict):
            _fail(f"--settings-from {path}: no 'settings' table (give a summary.json that paraswarm run wrote)")
        data = data["settings"]
    try:
        return Settings.from_dict(data, str(path))
    except SettingsError as exc:
        _fail(str(exc))


def _effective_settings(sc, assignments=(), settings_from: Path | None = None, flags=()):
    """The settings tree of a command: the scenario's (or ``--settings-from``'s), then the
    short-form options ``flags`` (``(key, value, option)``), then ``--set``, later winning."""
    from .settings import SettingsError, parse_assignment

    base = sc.settings if settings_from is None else _read_settings_file(settings_from)
    try:
        pairs = [(key, value, option) for key, value, option in flags]
        pairs += [(*parse_assignment(a), "--set") for a in assignments]
        tree = base
        for key, value, source in pairs:
            tree = tree.merged({key: value}, source)
        sc.check_settings(tree)  # the simulator's and the estimation's settings against the scenario
    except (SettingsError, ValueError) as exc:
        _fail(str(exc))
    return tree


# ------------------------------------------------------------------ short options
@dataclass(frozen=True)
class _Short:
    """A command-line option that stands for one setting (``--set KEY=VALUE``).

    Attributes
    ----------
    option : str
        The option's name.
    key : str
        The setting, ``SECTION.FIELD``.
    value : Any
        A flag's fixed value; ``None``: the option takes a value of the setting's type.
    switch : bool
        An ``--X/--no-X`` pair, always applied, with the command's own default ``default``.
    default : Any
        The switch's default.
    extra : dict
        More choices of a choice option: ``word -> (key, value)`` (``--method none``).
    """

    option: str
    key: str
    value: Any = None
    switch: bool = False
    default: Any = None
    extra: dict = dataclasses.field(default_factory=dict)


#: The short options of plan and run, by parameter name: type, choices, bounds and help
#: come from the setting's declaration (paraswarm.settings).
SHORT_OPTIONS: dict[str, _Short] = {
    "elements": _Short("--elements", "landing.elements"),
    "degree": _Short("--degree", "landing.degree"),
    "beta": _Short("--beta", "landing.beta"),
    "plan_method": _Short("--method", "run.method", extra={"none": ("run.replanning", False)}),
    "method": _Short("--method", "run.method"),
    "order": _Short("--order", "replan.order"),
    "max_passes": _Short("--max-passes", "replan.max_passes"),
    "replan_seed": _Short("--seed", "replan.seed"),
    "centralized_max_time": _Short("--centralized-max-time", "run.centralized_max_time_s"),
    "verify_sensitivity": _Short("--verify-sensitivity", "run.verify_pricing", True),
    "jobs": _Short("--jobs", "run.jobs"),
    "address": _Short("--address", "run.address"),
    "no_correction": _Short("--no-correction", "correction.enabled", False),
    "no_replan": _Short("--no-replan", "run.replanning", False),
    "no_nmpc_separation": _Short("--no-nmpc-separation", "run.neighbour_radius_m", 0.0),
    "no_wind_observer": _Short("--no-wind-observer", "nmpc.wind_observer_s", 0.0),
    "proximity_rule": _Short("--proximity-rule", "run.proximity_rule"),
    "compare_centralized": _Short("--compare-centralized", "run.compare_centralized", True),
    "verify_pricing": _Short("--verify-pricing", "run.verify_pricing", switch=True, default=True),
}


def _setting_field(key: str):
    """``(section class, field)`` of setting ``SECTION.FIELD``."""
    from .settings import SECTIONS

    section, _, name = key.partition(".")
    cls = SECTIONS[section]
    return cls, {f.name: f for f in dataclasses.fields(cls)}[name]


def _toml(v: Any) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else repr(v) if isinstance(v, float) else str(v)


def _short_type(short: _Short):
    """The click type of a short option: the setting's choices (its default first, then
    ``extra``), or its type within its declared bounds."""
    import typing

    from .fields import meta

    cls, f = _setting_field(short.key)
    md, tp = meta(f), typing.get_type_hints(cls)[f.name]
    if md["choices"]:
        ordered = sorted(md["choices"], key=lambda c: c != f.default)
        return click.Choice([str(c) for c in (*ordered, *short.extra)])
    lo = md["ge"] if md["ge"] is not None else md["gt"]
    hi = md["le"] if md["le"] is not None else md["lt"]
    if tp is int:
        if lo is None and hi is None:
            return click.INT
        return click.IntRange(None if lo is None else lo + (md["gt"] is not None),
                              None if hi is None else hi - (md["lt"] is not None))
    if tp is float:
        if lo is None and hi is None:
            return click.FLOAT
        return click.FloatRange(lo, hi, min_open=md["gt"] is not None, max_open=md["lt"] is not None)
    if tp is str:
        return click.STRING
    raise AssertionError(f"no short option for setting {short.key} of type {tp}")


def _short_help(short: _Short) -> str:
    """The option's help: the assignment it stands for and the setting's one-line doc."""
    from .fields import field_doc

    cls, f = _setting_field(short.key)
    doc = f"{short.key}: {field_doc(cls, f.name)}"
    if short.switch:
        return f"Short for --set {short.key}=true or false (this command's default: {_toml(short.default)}); {doc}."
    if short.value is not None:
        return f"Short for --set {short.key}={_toml(short.value)}; {doc}."
    extra = "".join(f"; {word}: short for --set {k}={_toml(v)}" for word, (k, v) in short.extra.items())
    return f"Short for --set {short.key}=VALUE; {doc}{extra}."


def _short_options(*names: str):
    """Decorate a command with the short options ``names`` (:data:`SHORT_OPTIONS`), in order."""
    def decorate(fn):
        for name in reversed(names):
            s = SHORT_OPTIONS[name]
            if s.switch:
                opt = click.option(f"{s.option}/--no-{s.option[2:]}", name, default=s.default, show_default=True,
                                   help=_short_help(s))
            elif s.value is not None:
                opt = click.option(s.option, name, is_flag=True, help=_short_help(s))
            else:
                opt = click.option(s.option, name, type=_short_type(s), default=None, help=_short_help(s))
            fn = opt(fn)
        return fn
    return decorate


def _short_flags(kw: dict, *names: str) -> list:
    """Remove the short options ``names`` from the parameters ``kw``; the ``(key, value,
    option)`` assignments of those given, in order."""
    flags = []
    for name in names:
        s, v = SHORT_OPTIONS[name], kw.pop(name)
        if s.switch:
            flags.append((s.key, v, s.option))
        elif s.value is not None:
            if v:
                flags.append((s.key, s.value, s.option))
        elif v in s.extra:
            flags.append((*s.extra[v], f"{s.option} {v}"))
        elif v is not None:
            flags.append((s.key, v, s.option))
    return flags


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="paraswarm")
def main() -> None:
    """Coordinated guidance and control of many parafoils landing together."""


class _ScenarioGroup(click.Group):
    """``scenario NAME`` prints a built-in scenario; ``scenario generate`` makes one."""

    def get_command(self, ctx, name):
        if name in BUILTIN_NAMES:
            @click.command(name, help=f"Print the built-in scenario {name!r} as TOML.")
            def show() -> None:
                click.echo(scenario_toml(name), nl=False)
            return show
        return super().get_command(ctx, name)

    def list_commands(self, ctx):
        return [*BUILTIN_NAMES, *super().list_commands(ctx)]


@main.group("scenario", cls=_ScenarioGroup)
def scenario_cmd() -> None:
    """Print a built-in scenario as TOML (paraswarm scenario paper) or generate a mass drop."""


@scenario_cmd.command("generate")
@click.option("--n", "n", type=click.IntRange(min=1), required=True, help="Number of parafoils.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed (heading scatter, the cluster's draws, and the run's seed).")
@click.option("--layout", default="stick", show_default=True, metavar="stick|grid|cluster",
              help="Release formation: stick (along the track, in passes of --per-stick), grid (a near-square "
                   "grid) or cluster (a seeded random cluster).")
@click.option("--spacing", type=click.FloatRange(min=0.0, min_open=True), default=80.0, show_default=True,
              help="Release spacing, m: along a stick, between grid neighbours, the least in a cluster; at "
                   "least --safety-distance.")
@click.option("--altitude", type=click.FloatRange(min=0.0, min_open=True), default=1500.0, show_default=True,
              help="Release altitude (of the first stick; the centre of the height levels), m.")
@click.option("--height-step", type=click.FloatRange(min=0.0), default=None,
              help="Height between release levels, m [default: 60 for stick, 5 for grid and cluster].")
@click.option("--levels", type=click.IntRange(min=1), default=4, show_default=True,
              help="Number of release heights the parafoils cycle over.")
@click.option("--per-stick", type=click.IntRange(min=1), default=16, show_default=True,
              help="Parafoils per aircraft pass (stick).")
@click.option("--stick-offset", type=float, default=250.0, show_default=True,
              help="Each further stick this much farther upwind, parallel to the first, m (stick).")
@click.option("--stick-climb", type=float, default=150.0, show_default=True,
              help="Each further stick this much higher, m (stick).")
@click.option("--points", type=click.Choice(["rings", "grid"]), default="rings", show_default=True,
              help="Landing-point layout.")
@click.option("--point-spacing", type=click.FloatRange(min=0.0, min_open=True), default=80.0, show_default=True,
              help="Distance between landing points, m.")
@click.option("--rings", type=click.IntRange(min=1), default=None,
              help="With --points rings: exactly this many rings, --point-spacing apart [default: rings at "
                   "--point-spacing, 2x, ..., as many as the points need].")
@click.option("--area-radius", type=click.FloatRange(min=0.0, min_open=True), default=300.0, show_default=True,
              help="Landing-area radius d_f, m.")
@click.option("--safety-distance", type=click.FloatRange(min=0.0, min_open=True), default=50.0, show_default=True,
              help="Safety distance d_s, m.")
@click.option("--wind", type=click.FloatRange(min=0.0), default=3.0, show_default=True,
              help="Known constant wind along +x, m/s.")
@click.option("--turbulence", default="light", show_default=True, metavar="none|light|moderate|severe",
              help="Dryden turbulence level: none, light, moderate or severe.")
@click.option("--turbulence-field", "turbulence_field", default="shared", show_default=True,
              metavar="shared|per-vehicle",
              help="shared: one turbulence field every vehicle flies through; per-vehicle: each its own (the "
                   "paper's).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the TOML here (default: standard output).")
def scenario_generate_cmd(n, seed, layout, spacing, altitude, height_step, levels, per_stick, stick_offset,
                          stick_climb, points, point_spacing, rings, area_radius, safety_distance, wind, turbulence,
                          turbulence_field, out) -> None:
    """Generate a mass-drop scenario: N parafoils released in sticks, a grid or a cluster, landing points on
    rings or a grid."""
    from .scenario.generator import generate_mass_drop
    from .scenario.io import dumps_scenario

    try:
        sc = generate_mass_drop(n, seed, layout=layout, spacing_m=spacing, altitude_m=altitude,
                                height_step_m=height_step, levels=levels, per_stick=per_stick,
                                stick_offset_m=stick_offset, stick_climb_m=stick_climb, points=points,
                                point_spacing_m=point_spacing, rings=rings, area_radius_m=area_radius,
                                safety_distance_m=safety_distance, wind_speed=wind, turbulence=turbulence,
                                turbulence_field=turbulence_field)
    except ScenarioError as exc:
        _fail(str(exc))
    text = dumps_scenario(sc)
    if out is None:
        click.echo(text, nl=False)
    else:
        out.write_text(text)
        click.echo(f"wrote {out} ({n} parafoils)", err=True)


@main.group("campaign")
def campaign_cmd() -> None:
    """Monte Carlo campaigns on Ray: run a campaign file, rebuild its statistics and page."""


@campaign_cmd.command("run")
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Campaign directory (Parquet parts, stats.json, campaign.html).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Runs at once (a local Ray's CPUs; default: every core).")
@click.option("--address", default=None, help="Join this Ray cluster (ray.init(address=...)) instead of a local Ray.")
@click.option("--resume/--no-resume", default=True, show_default=True,
              help="Skip the runs already stored in --out (--no-resume removes them first).")
@click.option("--retry-failed", is_flag=True,
              help="Also fly again the runs stored as failed (their flight raised), replacing their rows.")
def campaign_run_cmd(spec: Path, out: Path, workers, address, resume, retry_failed) -> None:
    """Fly every (scenario, variant, seed) of the campaign file SPEC on Ray, one task per
    run, storing each as it ends; then write stats.json and campaign.html.

    A run the engine loses (a node or worker dies under it) is flown again elsewhere, not
    stored as a failure. Exit status 130: interrupted (Ctrl-C, SIGTERM); 75: the Ray
    runtime was lost; either way every finished run is stored and the same command again
    resumes. Exit status 2: a worker runs another version of paraswarm."""
    import signal

    import shlex

    from .campaign import (CampaignCodeMismatch, CampaignEngineLost, CampaignError, CampaignInterrupted,
                           build_report, load_campaign, run_campaign)

    # Ctrl-C stops the campaign keeping every finished run, also where the process was
    # started with SIGINT ignored (a background job of a shell script); SIGTERM likewise
    # (run_campaign).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        camp = load_campaign(spec)
    except CampaignError as exc:
        _fail(str(exc))
    out.mkdir(parents=True, exist_ok=True)
    n = len(camp.scenarios) * len(camp.variants) * len(camp.seeds)
    click.echo(f"campaign {camp.name}: {len(camp.scenarios)} scenarios x {len(camp.variants)} variants x "
               f"{len(camp.seeds)} seeds = {n} runs into {out}", err=True)
    again = shlex.join(["paraswarm", "campaign", "run", str(spec), "--out", str(out)]
                       + (["--workers", str(workers)] if workers else []) + (["--address", address] if address else [])
                       + (["--retry-failed"] if retry_failed else []))
    try:
        res = run_campaign(camp, out, workers=workers, address=address, resume=resume,
                           spec_text=spec.read_text(encoding="utf-8"), retry_failed=retry_failed)
    except CampaignInterrupted as exc:
        build_report(out)
        click.echo(f"{exc}; run the same command again to resume", err=True)
        sys.exit(130)
    except CampaignEngineLost as exc:
        build_report(out)
        click.echo(f"campaign stopped: {exc}; resume with: {again}", err=True)
        sys.exit(75)
    except CampaignCodeMismatch as exc:
        build_report(out)
        _fail(f"campaign stopped: {exc}")
    stats = build_report(out)
    click.echo(f"{res.flown} runs flown, {res.skipped} already stored, {res.failed} failed"
               + (f", {res.engine_retries} flown again after the engine lost them" if res.engine_retries else "")
               + f"; {res.wall_time_s:.0f} s on {res.workers} workers")
    _echo_stats(stats)
    click.echo(f"wrote {out}/stats.json, {out}/campaign.html")


@campaign_cmd.command("report")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
def campaign_report_cmd(out: Path) -> None:
    """Rebuild stats.json and campaign.html of campaign directory OUT from its stored runs;
    list the failed runs and say when the directory holds runs of more than one code version."""
    from .campaign import build_report

    try:
        stats = build_report(out)
    except FileNotFoundError as exc:
        _fail(str(exc))
    _echo_stats(stats)
    click.echo(f"wrote {out}/stats.json, {out}/campaign.html")


def _echo_stats(stats: dict) -> None:
    click.echo(f"{'scenario':<16} {'variant':<16} {'runs':>5} {'fail':>4} {'CEP50':>6} {'CEP90':>6} {'P99':>6} "
               f"{'max':>6} {'<=10m':>6} {'unsafe':>6} {'[95 % CI]':>15} {'minsep':>7} {'RTF med':>7}")
    for sc, per in stats["groups"].items():
        for v, g in per.items():
            lo, hi = g["violation_rate_ci95"]
            click.echo(f"{sc[:16]:<16} {v[:16]:<16} {g['n_runs']:5d} {g['n_failed']:4d} {g['cep50_m']:6.1f} "
                       f"{g['cep90_m']:6.1f} {g['p99_m']:6.1f} {g['max_m']:6.1f} {g['within_10m']:6.1%} "
                       f"{g['violation_rate']:6.3f} [{lo:.3f}, {hi:.3f}] {g['min_separation_min_m']:7.1f} "
                       f"{g['rtf_median']:7.1f}")
    for sc, per in stats.get("failures", {}).items():
        for v, rows in per.items():
            click.echo(f"failed runs of {sc} / {v}: {len(rows)}")
            for r in rows:
                click.echo(f"  seed {r['seed']} ({r['attempts']} attempts): {r['error']}")
    versions = stats.get("code_versions", [])
    if len(versions) > 1:
        from .campaign.report import program_text

        click.echo(f"warning: {len(versions)} programs (code versions) among the stored runs: "
                   + "; ".join(f"{program_text(v)} {v['runs']} runs" for v in versions)
                   + f"; {stats['n_runs_not_counted']} runs not of the campaign as last run are not counted",
                   err=True)


@main.command("settings")
@click.argument("scenario", required=False)
@_settings_options
@click.option("--no-docs", is_flag=True, help="Values only, without the one-line docs.")
def settings_cmd(scenario, assignments, settings_from, no_docs) -> None:
    """Print the settings tree as TOML: every section and field with its value and one-line
    doc; with SCENARIO, --set or --settings-from, the tree those give."""
    from .settings import Settings

    if scenario is None and not assignments and settings_from is None:
        tree = Settings()
    else:
        tree = _effective_settings(_load(scenario or "paper"), assignments, settings_from)
    click.echo(tree.to_toml(docs=not no_docs), nl=False)


@main.command("trim")
@click.option("--brake", "delta_s", type=click.FloatRange(0.0, 1.0, max_open=True), default=None,
              help="Symmetric deflection of the glide (default: a table of several).")
def trim_cmd(delta_s: float | None) -> None:
    """Print the nominal vehicle's trim: glides, turn rates and kinematic-model speeds."""
    from .models.trim import glide, kinematic_speeds, turn_rate_curve

    brakes = [delta_s] if delta_s is not None else [0.0, 0.25, 0.5, 0.76]
    click.echo("steady straight glide (still air, nominal vehicle)")
    click.echo(f"{'delta_s':>8} {'u':>7} {'w':>6} {'theta':>7} {'alpha':>7} {'V':>6} {'v_h':>6} {'v_d':>6} {'L/D':>5}")
    for b in brakes:
        g = glide(None, b)
        click.echo(f"{b:8.2f} {g.state[6]:7.2f} {g.state[8]:6.2f} {g.theta_deg:7.2f} {g.alpha_deg:7.2f} "
                   f"{g.airspeed:6.2f} {g.horizontal_speed:6.2f} {g.sink_rate:6.2f} {g.glide_ratio:5.2f}")
    click.echo("\nsteady turns: turn rate (rad/s) against asymmetric deflection delta_a")
    for b in brakes:
        curve = turn_rate_curve(None, b, np.linspace(0.0, 1.0 - b, 6))
        row = "  ".join(f"{p.delta_a:.2f}:{p.turn_rate:.4f}" for p in curve)
        click.echo(f"delta_s={b:.2f}  {row}")
    click.echo("\nkinematic model (eq. 10) speeds")
    for b in brakes:
        k = kinematic_speeds(None, b)
        click.echo(f"delta_s={b:.2f}  v_h={k.v_h:.3f} m/s  v_d={k.v_d:.3f} m/s  psi_dot_max={k.psi_dot_max:.4f} rad/s")


@main.command("wind")
@click.option("--altitude", type=float, required=True, help="Altitude above the landing area, m.")
@click.option("--airspeed", type=click.FloatRange(min=0.0, min_open=True), required=True, help="Airspeed, m/s.")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), required=True, help="Length, s.")
@click.option("--dt", type=click.FloatRange(min=0.0, min_open=True), default=0.1, show_default=True,
              help="Sample period, s.")
@click.option("--intensity", type=click.Choice(["light", "moderate", "severe"], case_sensitive=False),
              default="light", show_default=True, help="Turbulence level (MIL-F-8785C intensity).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the realisation.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="CSV file.")
def wind_cmd(altitude, airspeed, duration, dt, intensity, seed, out) -> None:
    """Write one Dryden realisation at constant altitude: columns t,u,v,w (m/s, mean-wind axes)."""
    from .wind.dryden import DrydenTurbulence, intensities, scale_lengths

    if not np.isfinite(altitude) or altitude < 0:
        _fail(f"--altitude: expected a non-negative altitude in m, got {altitude}")
    d = DrydenTurbulence(intensity, 1, seed)
    data = d.series(altitude, airspeed, duration, dt)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(out, data, delimiter=",", header="t,u,v,w", comments="", fmt="%.6f")
    su, sv, sw = intensities(altitude, intensity)
    lu, lv, lw = scale_lengths(altitude, intensity)
    click.echo(f"wrote {len(data)} samples to {out}")
    click.echo(f"standard: sigma_u,v,w = {float(su):.3f}, {float(sv):.3f}, {float(sw):.3f} m/s; "
               f"L_u,v,w = {float(lu):.1f}, {float(lv):.1f}, {float(lw):.1f} m")
    click.echo("sample:   std u,v,w = " + ", ".join(f"{s:.3f}" for s in data[:, 1:].std(axis=0)) + " m/s")


@main.command("simulate")
@click.argument("scenario", default="paper")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--brake", type=click.FloatRange(0.0, 1.0), default=None,
              help="Constant symmetric deflection (default: the scenario's vehicle.trim_brake).")
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Override the scenario's seed.")
@_settings_options
def simulate_cmd(scenario: str, out: Path, brake: float | None, seed: int | None, assignments, settings_from) -> None:
    """Fly SCENARIO open loop at a constant symmetric brake; write trajectories, summary, figure."""
    from .report.figures import trajectories_3d
    from .report.outputs import trajectory_rows, write_json, write_trajectories_csv
    from .sim.simulator import TruthSimulator

    sc = _load(scenario)
    tree = _effective_settings(sc, assignments, settings_from)
    seed = sc.seed if seed is None else seed
    brake = sc.vehicle.trim_brake if brake is None else brake
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    sim = TruthSimulator(sc.vehicle_params(seed), sc.initial_states(), sc.wind_field(seed), sc.sim_config(tree.sim))
    progress = _FlightBar(f"simulate {sc.name}", sc)
    complete = True
    try:
        sim.run_open_loop(np.full((sc.n, 2), brake), progress=lambda m: progress(m.t, int(m.airborne.sum())))
    except KeyboardInterrupt:
        complete = False
        click.echo("\ninterrupted: writing what was simulated so far", err=True)
    except (RuntimeError, FloatingPointError) as exc:
        complete = False
        click.echo(f"\nsimulation stopped: {exc}", err=True)
    progress.done()
    t, x, u, _ = sim.log.arrays()
    td_u = np.full((sc.n, 2), brake)
    rows = trajectory_rows(t, x, u, sim.touchdown_time, sim.touchdown_state, td_u)
    write_trajectories_csv(out / "trajectories.csv", rows)
    summary = {
        "scenario": sc.name,
        "seed": seed,
        "complete": complete,
        "n_parafoils": sc.n,
        "brake": brake,
        "settings": {"sim": tree.to_dict()["sim"]},
        "touchdown": [[float(s[0]), float(s[1])] for s in sim.touchdown_state],
        "touchdown_time_s": sim.touchdown_time,
        "parafoils": [
            {"id": i + 1, "touchdown_x": sim.touchdown_state[i, 0], "touchdown_y": sim.touchdown_state[i, 1],
             "touchdown_time_s": sim.touchdown_time[i], "landed": bool(np.isfinite(sim.touchdown_time[i]))}
            for i in range(sc.n)
        ],
        "wall_time_s": time.perf_counter() - wall0,
    }
    write_json(out / "summary.json", summary)
    trajectories_3d(out / "trajectories_3d.png", rows, sc.landing.points_array(), sc.landing.center,
                    sc.landing.area_radius, f"{sc.name}: open loop, delta_s = {brake:g}")
    click.echo(f"wrote {out / 'trajectories.csv'}, {out / 'summary.json'}, {out / 'trajectories_3d.png'}")
    for i in range(sc.n):
        s = sim.touchdown_state[i]
        click.echo(f"parafoil {i + 1}: touchdown at ({s[0]:8.1f}, {s[1]:8.1f}) m, t = {sim.touchdown_time[i]:6.1f} s")
    if not complete:
        sys.exit(130)


def _cost_table(R, assignment) -> str:
    n, m = R.shape
    lines = ["parafoil " + "".join(f"{'LP ' + str(k + 1):>10}" for k in range(m))]
    for i in range(n):
        cells = []
        for k in range(m):
            v = f"{R[i, k]:.4f}"
            cells.append(f"{'[' + v + ']' if assignment[i] == k else v:>10}")
        lines.append(f"{i + 1:>8} " + "".join(cells))
    return "\n".join(lines)


@main.command("plan")
@click.argument("scenario", default="paper")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@_short_options("verify_sensitivity", "elements", "degree", "beta", "plan_method", "order", "max_passes",
                "replan_seed", "centralized_max_time")
@_settings_options
def plan_cmd(scenario: str, out: Path, assignments, settings_from, **short) -> None:
    """The coordinated loop's plan at t0, as paraswarm run makes it: every parafoil prices
    the landing points by NLP sensitivity, the points are allocated, each parafoil plans
    to its point (eq. 11-21) and the conflicts are removed (eq. 22-25, or eq. 8)."""
    from .loop.coordinated import plan_initial
    from .report.plan import write_plan

    sc = _load(scenario)
    flags = _short_flags(short, "elements", "degree", "beta", "order", "max_passes", "replan_seed",
                         "centralized_max_time", "verify_sensitivity", "plan_method")
    tree = _effective_settings(sc, assignments, settings_from, flags)
    click.echo(f"plan {sc.name}: {sc.n} parafoils, {len(sc.landing.points)} landing points, conflicts removed at "
               f"d_s + replan.buffer_m = {sc.landing.safety_distance + tree.replan.buffer_m:g} m", err=True)
    if tree.run.method.startswith("centralized") and tree.run.replanning:
        click.echo(f"centralized solve ({tree.run.method}), time limit {tree.run.centralized_max_time_s:g} s ...",
                   err=True)
    plan, events = plan_initial(sc, tree)
    data = write_plan(out, plan, sc, tree, events)
    click.echo("control energy R (sensitivity, second order); [ ] = assigned")
    click.echo(_cost_table(plan.cost_matrix, plan.assignment))
    if plan.cost_matrix_resolved is not None:
        err = np.abs(plan.cost_matrix / plan.cost_matrix_resolved - 1)
        click.echo(f"sensitivity vs re-solve: max relative error {np.nanmax(err):.2e}")
    for label, rep in (("before", plan.conflicts_before), ("after", plan.conflicts_after)):
        pairs = ", ".join(f"{c.i + 1}-{c.j + 1} {c.min_distance_m:.2f} m at {c.time_s:.1f} s" for c in rep.conflicts)
        click.echo(f"conflicts {label} ({plan.method}): {pairs or 'none'}; min separation "
                   f"{rep.min_separation_m:.2f} m")
    if data["replanned"]:
        click.echo("replanned (in order): " + ", ".join(str(i) for i in data["replanned"]))
    for e in plan.escalation:
        verdict = "adopted" if e["adopted"] else "not adopted" + (f" ({e['status']})" if "status" in e else "")
        click.echo(f"escalation: {e['step']} of {', '.join(str(a) for a in e['cluster'])}: {verdict}; closest "
                   f"{e['closest_before_m']:.2f} -> {e['closest_after_m']:.2f} m, {e['time_s']:.1f} s")
    click.echo(f"total control energy {data['total_control_energy']:.4f}")
    if plan.method != "none" and not plan.conflicts_after.clean:
        click.echo(f"warning: conflicts remain after {plan.method}: see conflicts_after in plan.json", err=True)
    for f in data["coordination"]["failures"]:
        click.echo(f"replanning failed: parafoil {f['parafoil']} pass {f['pass']}: {f['status']} "
                   "(kept its previous trajectory)", err=True)
    ci = plan.centralized_info
    if ci and not ci.get("success", True):
        click.echo(f"centralized solve failed ({ci.get('status')}): the sequential plan is kept", err=True)
    click.echo("timing: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in plan.timing_s.items()))
    weak = [s for s in data["solves"] if s.get("success") and not s.get("beta_ok", True)]
    if weak:
        click.echo(f"warning: in {len(weak)} solves a terminal multiplier saturates at beta = {tree.landing.beta:g} "
                   "with a nonzero miss (the paper's beta >= ||lambda||_inf fails): the l1 penalty is not exact "
                   "there; re-run with a larger --beta (e.g. 10x), and points that still miss are unreachable",
                   err=True)
    for s in data["solves"]:
        if not s.get("success", True):
            click.echo(f"solve failed: {s['kind']} parafoil {s['parafoil']}: {s.get('status')}", err=True)
    for tr in data["trajectories"]:
        if not tr["reachable"]:
            m = tr["terminal_miss"]
            click.echo(f"parafoil {tr['id']}: landing point {tr['landing_point'] + 1} not met (miss "
                       f"{float(np.hypot(m['x_m'], m['y_m'])):.1f} m horizontal, {m['h_m']:.1f} m in altitude, "
                       f"{np.degrees(m['psi_rad']):.1f} deg in heading)", err=True)
    click.echo(f"wrote {out / 'plan.json'}, {out / 'plan_3d.png'}, {out / 'plan_distances.png'}"
               + (f", {out / 'drop.kml'}, {out / 'drop.geojson'}" if sc.origin is not None else ""))


@main.command("release")
@click.argument("scenario", default="paper")
@click.option("--heading", "heading_deg", type=float, required=True,
              help="Run-in heading, deg counter-clockwise from +x (the scenario's convention; on the map +x is "
                   "east: 0 flies east, 90 north; compass bearing = 90 - heading). The vehicles leave with it.")
@click.option("--ground-speed", "ground_speed", type=float, required=True,
              help="The aircraft's ground speed along the run-in, m/s.")
@click.option("--altitude", type=float, required=True,
              help="Release altitude h in the scenario's frame (as a release position's h; on the map above "
                   "[origin]'s ground), m.")
@click.option("--exit-interval", "exit_interval", type=float, default=None,
              help="Seconds between exits [default: 5, the rule of thumb between solo exits on a skydiving jump "
                   "run].")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a scenario TOML with these releases (and FILE.kml, FILE.geojson of the regions and the "
                   "run-in for a scenario with an [origin]).")
@_settings_options
def release_cmd(scenario: str, heading_deg, ground_speed, altitude, exit_interval, out, assignments,
                settings_from) -> None:
    """Plan the releases of SCENARIO's vehicles from a straight run-in: each vehicle's launch acceptability
    region at --altitude (eq. 10's reach in the forecast's wind less the forecast-error margin), the window of
    first exits along the run-in that puts every vehicle inside its region, and the computed air release point
    (the largest worst margin). Exit status 1: the run-in opens no window (the message says by how much and
    what would open one)."""
    from .planning.release import EXIT_INTERVAL_S, NoWindow
    from .report.release import plan_drop, release_scenario, release_table

    sc = _load(scenario)
    tree = _effective_settings(sc, assignments, settings_from)
    interval = EXIT_INTERVAL_S if exit_interval is None else exit_interval
    z_f, d_s = sc.landing.altitude, sc.landing.safety_distance
    lowest = z_f + tree.phases.terminal_m
    if not np.isfinite(heading_deg):
        _fail(f"--heading: expected a finite angle in deg (counter-clockwise from +x), got {heading_deg}")
    if not (np.isfinite(ground_speed) and ground_speed > 0):
        _fail(f"--ground-speed: expected a positive speed in m/s, got {ground_speed}")
    if not (np.isfinite(interval) and interval > 0):
        _fail(f"--exit-interval: expected a positive time in s, got {interval}")
    if not np.isfinite(altitude) or altitude <= z_f:
        _fail(f"--altitude: {altitude} m is not above the landing altitude (landing.altitude = {z_f:g} m); "
              f"give a higher release")
    if altitude < lowest:
        _fail(f"--altitude: {altitude:g} m is below the terminal phase's top (landing.altitude + "
              f"phases.terminal_m = {lowest:g} m), where releases are planned from; give at least {lowest:g}")
    if ground_speed * interval < d_s:
        _fail(f"--exit-interval: exits {ground_speed * interval:.1f} m apart (ground speed x interval) are "
              f"within the safety distance d_s = {d_s:g} m, which the scenario's release check refuses; give "
              f"at least {d_s / ground_speed:.2f} s")
    try:
        drop = plan_drop(sc, tree, np.radians(heading_deg), ground_speed, altitude, interval)
    except NoWindow as exc:
        click.echo(f"paraswarm: no release window: {exc.args[0]}", err=True)
        sys.exit(1)
    click.echo(release_table(sc, drop))
    if out is not None:
        from .report.maps import write_maps
        from .scenario.io import dumps_scenario

        out.parent.mkdir(parents=True, exist_ok=True)
        try:
            released = release_scenario(sc, drop, out.stem, out.parent)
        except ScenarioError as exc:
            _fail(f"--out: the released scenario does not load: {exc}")
        out.write_text(dumps_scenario(released), encoding="utf-8")
        maps = write_maps(out.parent, released, regions=drop.regions(), run_in=drop.run_in(), stem=out.stem)
        click.echo("wrote " + ", ".join([str(out), *(str(out.parent / f) for f in maps)]))


@main.command("run")
@click.argument("scenario", default="paper")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("out"), show_default=True,
              help="Output directory.")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Override the scenario's seed (with --settings-from, default: the summary's).")
@click.option("--only", "only", type=click.IntRange(min=1), default=None,
              help="Fly parafoil ID alone (all are priced and allocated).")
@click.option("--compare/--no-compare", default=None,
              help="Also fly the same seed without correction and without replanning (the paper's Fig. 11, 14); "
                   "default: for a built-in scenario (paper), not for a scenario file.")
@_short_options("jobs", "address", "no_correction", "no_replan", "no_nmpc_separation", "no_wind_observer",
                "method", "proximity_rule", "compare_centralized", "centralized_max_time", "verify_pricing")
@_settings_options
def run_cmd(scenario: str, out: Path, seed, only, compare: bool, assignments, settings_from, **short) -> None:
    """Fly the coordinated closed loop (Algorithms 1-2): pricing, allocation, collision-free
    replanning, guidance re-plans with model correction, NMPC tracking; write the report."""
    from .codegen import cache_dir
    from .loop.comparisons import fly_comparisons
    from .loop.coordinated import fly
    from .report.run import write_run

    sc = _load(scenario)
    if only is not None and only > sc.n:
        _fail(f"--only {only}: scenario {sc.name!r} has parafoils 1..{sc.n}")
    if compare is None:
        compare = compares_by_default(scenario)
    flags = _short_flags(short, "no_correction", "no_replan", "no_nmpc_separation", "no_wind_observer",
                         "compare_centralized", "verify_pricing", "jobs", "address", "method", "proximity_rule",
                         "centralized_max_time")
    tree = _effective_settings(sc, assignments, settings_from, flags)
    if seed is None:
        seed = _summary_seed(settings_from) if settings_from is not None else sc.seed
    only_ids = None if only is None else (only - 1,)
    out.mkdir(parents=True, exist_ok=True)
    n_flown = sc.n if only_ids is None else 1
    bars = []

    def show(label):
        bars.append(_FlightBar(label, sc, n_flown))
        return bars[-1]

    def done():
        if bars:
            bars.pop().done()

    res = fly(sc, seed, tree, only=only_ids, progress=show(f"run {sc.name}"), events_path=out / "events.jsonl")
    done()
    interrupted = not res.complete
    companions = {}
    if compare and not interrupted:
        companions, complete = fly_comparisons(sc, seed, tree, only=only_ids, progress=show, done=done)
        interrupted = not complete
    summary = write_run(out, res, sc, companions, extra={"settings": tree.to_dict(), "only": only})
    err = summary["max_landing_error_m"]
    click.echo(f"{sc.name}, seed {seed}: {len(res.flown)} parafoils, max landing error "
               f"{err:.2f} m, mean {summary['mean_landing_error_m']:.2f} m; min separation "
               f"{summary['min_separation_m'] if summary['min_separation_m'] is not None else float('nan'):.2f} m, "
               f"{len(summary['separation_violations'])} pairs within d_s; "
               f"{summary['solver_failures']} solver failures; real-time factor {summary['real_time_factor']:.1f}"
               if err is not None else f"{sc.name}: no parafoil landed")
    build = summary["timing_s"].get("codegen_build") or 0.0
    if build > 1.0:
        click.echo(f"(this run waited {build:.0f} s of its {summary['wall_time_s']:.0f} s for its C code; "
                   f"cached in {cache_dir()} for the next runs)")
    from .codegen import pending_builds

    if pending_builds():
        click.echo(f"({pending_builds()} C builds continue in the background into {cache_dir()}; until they "
                   "finish, runs fly those functions interpreted: same results, slower)")
    click.echo(f"wrote {out}/: " + ", ".join(summary["files"]))
    if interrupted:
        click.echo("interrupted: the files hold the flight so far (summary complete = false)", err=True)
        sys.exit(130)


def compares_by_default(scenario: str) -> bool:
    """Whether ``paraswarm run SCENARIO`` flies the comparison flights without ``--compare``
    or ``--no-compare``: for a built-in scenario (whose report reproduces the paper's
    Fig. 11 and 14), not for a scenario file (one flight)."""
    return not Path(scenario).is_file()


def _summary_seed(path: Path) -> int:
    """The seed a summary.json records (``--settings-from`` without ``--seed``)."""
    import json

    try:
        seed = json.loads(path.read_text(encoding="utf-8")).get("seed") if path.suffix == ".json" else None
    except (OSError, ValueError):
        seed = None
    if not isinstance(seed, int) or isinstance(seed, bool):
        _fail(f"--settings-from {path}: no seed recorded there; give --seed N")
    return seed


if __name__ == "__main__":  # pragma: no cover
    main()
