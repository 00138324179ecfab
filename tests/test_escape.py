"""The escape oracle (paraswarm.analysis.escape): the replay is the flight, a constructed
head-on pair with time to turn has an escape and one a second from meeting has none, and
the chosen manoeuvre's closest approach agrees with an independent integration."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.analysis.escape import (MANOEUVRES, escape_run, flight_from_directory, flight_from_result,
                                       flight_from_simulator, truth_wind)
from paraswarm.models.params import ParafoilParams
from paraswarm.models.sixdof import dynamics_functions
from paraswarm.models.trim import glide
from paraswarm.settings import Settings
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind.field import WindField

ROOT = Path(__file__).resolve().parents[1]
FLOWN = MANOEUVRES[:1]  # the logged controls only
STRAIGHT = {"flown", "hold", "trim", "brake", "no-brake"}  # the head-on pair's manoeuvres without a turn


def _random_flight(sc, seed, ids, seconds=30.0, wind_seed=None):
    """Vehicles ``ids`` of ``sc`` released as the loop releases them and flown in their
    truth wind (``truth_wind``'s, with ``wind_seed`` if given) for ``seconds`` with
    deflections drawn anew every second."""
    tree = sc.settings
    params = sc.vehicle_params(seed)
    wind = truth_wind(sc, seed if wind_seed is None else wind_seed, ids, tree)
    sim = TruthSimulator([params[a] for a in ids], sc.initial_states()[ids], wind, sc.sim_config(tree.sim))
    rng = np.random.default_rng(7)
    for _ in range(int(seconds)):
        sim.advance(1.0, rng.uniform(0.0, 1.0, (len(ids), 2)))
    return flight_from_simulator(sim, lambda k, copies=1: truth_wind(sc, seed, [ids[k]] * copies, tree),
                                 sc.landing.safety_distance, trim_brake=sc.vehicle.trim_brake, ids=ids)


@pytest.mark.parametrize("field", ["per-vehicle", "shared"])
def test_the_replay_of_the_logged_controls_is_the_logged_flight(sc, field):
    sc = dataclasses.replace(sc, wind=dataclasses.replace(sc.wind, turbulence_field=field))
    f = _random_flight(sc, 11, [1, 4])
    r = escape_run(f, starts=(15.0, 5.0), manoeuvres=FLOWN, pairs=[(0, 1)])
    d = f.separation(0, 1)
    for s in r.pairs[0].starts:
        assert s.replay_error_m < 1e-9  # metres, over the whole replay of both vehicles
        window = (f.t >= s.t_start - 1e-9) & (f.t <= s.t_end + 1e-9)
        assert s.closest_m[0, 0] == pytest.approx(np.nanmin(d[window]), abs=1e-9)
        assert s.flown_closest_m == pytest.approx(np.nanmin(d[window]), abs=1e-9)
    # another realisation of the turbulence is not the flight: the check can fail
    other = _random_flight(sc, 11, [1, 4], wind_seed=12)
    other.wind = f.wind
    assert escape_run(other, starts=(5.0,), manoeuvres=FLOWN, pairs=[(0, 1)]).pairs[0].starts[0].replay_error_m > 0.1


@pytest.mark.slow
def test_the_replay_reproduces_a_coordinated_run(sc, tmp_path):
    """The oracle's truth wind is the wind fly() flew: the pair of a closed-loop run
    replayed from its release by the logged controls follows the logged trajectories."""
    from paraswarm.loop.coordinated import fly

    tree = Settings().replace(run={"verify_pricing": False})
    res = fly(sc, 4, tree, only=(0, 3))
    f = flight_from_result(res, sc, tree)
    assert f.ids == [0, 3]
    t_ca = f.t[int(np.nanargmin(f.separation(0, 1)))]
    r = escape_run(f, starts=(t_ca - 5.0,), manoeuvres=FLOWN, pairs=[(0, 1)])
    s = r.pairs[0].starts[0]
    assert s.t_start == pytest.approx(5.0, abs=0.11)
    assert s.replay_error_m < 1e-6  # metres over about 130 s of flight
    assert s.closest_m[0, 0] == pytest.approx(s.flown_closest_m, abs=1e-6)


def _head_on(seconds_to_meet=25.0, brake=0.25):
    """Two nominal vehicles at the same height flying at each other in still air,
    no turbulence, flown straight at trim until they have met, with the conflict predicted at 8 s."""
    p = ParafoilParams()
    steady = glide(p, brake)
    g = steady.state
    gap = 2.0 * steady.horizontal_speed * seconds_to_meet
    a, b = g.copy(), g.copy()
    a[:3], b[:3] = (0.0, 0.0, 600.0), (gap, 0.0, 600.0)
    b[5] = np.pi

    def wind(k, copies=1):
        return WindField(0.0, "none", copies, seed=0)

    cfg = SimConfig(dt=0.05, wind_dt=0.1)
    sim = TruthSimulator([p, p], np.array([a, b]), wind(0, 2), cfg)
    sim.advance(seconds_to_meet + 10.0, np.full((2, 2), brake))
    events = [{"t": 8.0, "type": "conflict", "pair": [2, 1], "min_distance_m": 0.0, "at_s": seconds_to_meet,
               "stage": "detected"}]
    return flight_from_simulator(sim, wind, 50.0, trim_brake=brake, events=events, label="head-on"), p


def test_a_head_on_pair_with_time_to_turn_has_an_escape_and_one_about_to_meet_has_none():
    f, _ = _head_on()
    r = escape_run(f, starts=("first", 20.0, 1.0))
    assert r.verdict == "miss" and len(r.pairs) == 1
    pair = r.pairs[0]
    assert pair.pair == (1, 2) and pair.closest_m < 5.0 and pair.t_closest_s == pytest.approx(25.0, abs=0.2)
    first, early, late = pair.starts
    assert (first.label, early.label, late.label) == ("first", "-20 s", "-1 s")
    assert first.t_start == pytest.approx(8.0) and first.event["type"] == "conflict"
    assert early.t_start == pytest.approx(pair.t_closest_s - 20.0, abs=0.11)
    for s in (first, early):
        assert s.escape and s.best_closest_m >= 50.0
        assert s.flown_closest_m < 5.0
        assert set(s.best) - STRAIGHT  # at least one of them turns
    # a second from meeting they are about 32 m apart and closing: nothing keeps 50 m
    assert not late.escape and late.best_closest_m < 50.0
    # both keeping straight is the flight: the flown combination repeats the flown distance
    k = late.manoeuvres.index("flown")
    assert late.closest_m[k, k] == pytest.approx(late.flown_closest_m, abs=1e-6)
    only_late = escape_run(f, starts=(1.0,))
    assert only_late.verdict == "floor"


def _manoeuvre_controls(m, since, trim):
    return m.controls(since, (trim, trim), trim)[0]


def test_the_chosen_manoeuvre_agrees_with_an_independent_integration():
    """solve_ivp (DOP853, rtol 1e-10) of the 6-DOF dynamics (eq. 1-2) in the frozen wind
    of the constructed pair, sampled every 0.01 s: the oracle's closest approach (RK4 at
    0.05 s, sampled every 0.1 s) agrees within 0.1 m (a pair closing at <= 35 m/s moves
    <= 1.75 m along its track in half a sample, which changes a 50 m distance by < 0.04 m)."""
    f, p = _head_on()
    r = escape_run(f, starts=(20.0,))
    s = r.pairs[0].starts[0]
    by_name = {m.name: m for m in MANOEUVRES}
    fun = dynamics_functions().f_lr
    P = p.to_vector()
    w = np.zeros(3)
    ks = int(np.searchsorted(f.t, s.t_start + 1e-9) - 1)
    grid = np.arange(0.0, s.t_end - s.t_start + 1e-9, 0.01)
    tracks = []
    for k, name in enumerate(s.best):
        m = by_name[name]
        cuts = sorted({0.0, min(m.switch_s, grid[-1]), grid[-1]})
        x, pieces = f.x[ks, k].copy(), []
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            if hi <= lo:
                continue
            u = _manoeuvre_controls(m, lo, f.trim_brake) if m.kind != "flown" else f.u[ks, k]
            sol = solve_ivp(lambda _t, y: np.asarray(fun(y, u, w, P)).ravel(), (lo, hi), x, method="DOP853",
                            rtol=1e-10, atol=1e-8, dense_output=True)
            x = sol.y[:, -1]
            pieces.append((lo, hi, sol.sol))
        pos = np.empty((grid.size, 3))
        for i, tau in enumerate(grid):
            lo, hi, sol = next(pc for pc in pieces if pc[0] - 1e-12 <= tau <= pc[1] + 1e-12)
            pos[i] = sol(tau)[:3]
        tracks.append(pos)
    independent = float(np.min(np.linalg.norm(tracks[0] - tracks[1], axis=1)))
    assert s.best_closest_m == pytest.approx(independent, abs=0.1)
    assert independent >= 50.0


def test_a_run_directory_is_read_as_paraswarm_run_writes_it(sc, tmp_path):
    """summary.json, trajectories.csv (9 significant digits) and events.jsonl: the replay
    from the directory follows the logged flight to the CSV's precision."""
    from paraswarm.report.outputs import trajectory_rows, write_trajectories_csv

    ids = [1, 4]
    tree = sc.settings
    params = sc.vehicle_params(11)
    sim = TruthSimulator([params[a] for a in ids], sc.initial_states()[ids], truth_wind(sc, 11, ids, tree),
                         sc.sim_config(tree.sim))
    rng = np.random.default_rng(3)
    for _ in range(30):
        sim.advance(1.0, rng.uniform(0.0, 1.0, (2, 2)))
    t, x, u, _ = sim.log.arrays()
    rows = trajectory_rows(t, x, u, sim.touchdown_time, sim.touchdown_state, sim.u)
    rows[:, 1] = np.asarray(ids)[rows[:, 1].astype(int) - 1] + 1
    write_trajectories_csv(tmp_path / "trajectories.csv", rows)
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "paper", "seed": 11,
                                                       "settings": tree.to_dict()}))
    (tmp_path / "events.jsonl").write_text(json.dumps({"t": 4.0, "type": "proximity", "agents": [5, 2]}) + "\n")
    f = flight_from_directory(tmp_path)
    assert f.ids == ids and f.seed == 11 and f.d_s == sc.landing.safety_distance
    r = escape_run(f, starts=("first", 10.0), manoeuvres=FLOWN, pairs=[(0, 1)])
    first, before = r.pairs[0].starts
    assert first.label == "first" and first.t_start == pytest.approx(4.0)
    assert first.replay_error_m < 1e-4 and before.replay_error_m < 1e-4


def test_the_bench_refuses_bad_input_with_one_line(tmp_path):
    for args, word in (([str(tmp_path)], "neither a run directory"), (["--starts", "first,soon", str(tmp_path)],
                                                                        "--starts")):
        p = subprocess.run([sys.executable, str(ROOT / "bench" / "escape.py"), *args], capture_output=True, text=True,
                           cwd=ROOT / "bench")
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0]


def test_a_campaign_directory_re_flies_its_unsafe_runs_with_their_settings(tmp_path, monkeypatch):
    """campaign_escapes flies the stored rows of the campaign as last run (its manifest's
    run ids) with a pair within d_s (and only those), each with its scenario, variant
    settings and seed from the directory's campaign.toml, and says when the flight no
    longer has the stored number of pairs."""
    import pandas as pd

    import paraswarm.analysis.escape as esc

    (tmp_path / "campaign.toml").write_text('name = "c"\nscenarios = ["paper"]\nseeds = { first = 1, count = 3 }\n'
                                            '[[variant]]\nname = "base"\n'
                                            '[[variant]]\nname = "wide"\nset = { "landing.beta" = 2.5 }\n')
    (tmp_path / "runs").mkdir()
    rows = [dict(run_id=f"r{k}", scenario="paper", variant=v, seed=s, status=st, separation_violations=n, d_s=50.0)
            for k, (v, s, st, n) in enumerate([("base", 1, "ok", 0), ("base", 2, "ok", 1), ("wide", 3, "ok", 2),
                                                ("wide", 1, "failed", 1), ("base", 3, "ok", 1)])]
    pd.DataFrame(rows).to_parquet(tmp_path / "runs" / "part.parquet")
    # r4: a run of another program, not of the campaign as last run
    (tmp_path / "manifest.json").write_text(json.dumps({"run_ids": ["r0", "r1", "r2", "r3"]}))
    flown = []
    head_on, _ = _head_on()

    def fake_fly(sc, seed, settings, only=None):
        flown.append((sc.name, seed, settings.landing.beta, only))
        return "result"

    monkeypatch.setattr(esc, "fly", fake_fly)
    monkeypatch.setattr(esc, "flight_from_result", lambda res, sc, tree, label: dataclasses.replace(head_on,
                                                                                                     label=label))
    out = esc.campaign_escapes(tmp_path, starts=(20.0,))
    default_beta = Settings().landing.beta
    assert flown == [("paper", 2, default_beta, None), ("paper", 3, 2.5, None)]
    assert [r.label for r in out] == ["paper/base seed 2", "paper/wide seed 3"]
    assert all(r.verdict == "miss" for r in out)
    assert out[0].note == "" and "the stored run had 2" in out[1].note
