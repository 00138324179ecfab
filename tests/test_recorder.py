"""The recorder (paraswarm.coordination.recorder) and the agent's report built on it."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from paraswarm.coordination.messages import AGENT_CHANNELS, AgentReport
from paraswarm.coordination.recorder import Recorder


class _Seq:
    """A stand-in for a logged object that is a sequence (it must stay one element)."""

    def __init__(self, n):
        self.n = n

    def __len__(self):
        return self.n

    def __getitem__(self, k):
        if k >= self.n:
            raise IndexError(k)
        return k


def test_log_columns_and_rows():
    rec = Recorder({"nmpc": ("solve_time_s", "success")})
    assert rec.channels == ("nmpc",) and "nmpc" in rec and "wind" not in rec
    assert rec.size("nmpc") == 0 and rec.rows("nmpc") == []
    assert rec["nmpc"]["t"].shape == (0,)
    rec.log("nmpc", 1, solve_time_s=0.01, success=True)
    rec.log("nmpc", 2.0, success=False, solve_time_s=0.02)  # any keyword order
    assert rec.fields("nmpc") == ("t", "solve_time_s", "success")
    assert rec.column("nmpc", "t") == [1.0, 2.0] and type(rec.column("nmpc", "t")[0]) is float
    assert rec.column("nmpc", "success") == [True, False]
    assert rec.rows("nmpc") == [(1.0, 0.01, True), (2.0, 0.02, False)]
    assert rec.rows("nmpc", "success", "t") == [(True, 1.0), (False, 2.0)]
    cols = rec["nmpc"]
    assert list(cols) == ["t", "solve_time_s", "success"]
    np.testing.assert_array_equal(cols["solve_time_s"], [0.01, 0.02])
    assert cols["success"].dtype == bool and cols["t"].dtype == float
    # the column lists are copies: changing one changes nothing recorded
    rec.column("nmpc", "t").append(9.0)
    assert rec.size("nmpc") == 2


def test_channels_declare_themselves_and_keep_their_fields():
    rec = Recorder()
    rec.log("reference", 0.0, kind="assigned", trajectory=_Seq(3))
    rec.log("reference", 10.0, kind="guidance", trajectory=_Seq(4))
    cols = rec["reference"]
    assert cols["kind"].tolist() == ["assigned", "guidance"]
    assert cols["trajectory"].dtype == object and cols["trajectory"].shape == (2,)
    assert [len(s) for s in cols["trajectory"]] == [3, 4]
    with pytest.raises(ValueError, match="records"):
        rec.log("reference", 20.0, kind="replan")
    with pytest.raises(ValueError, match="has fields"):
        rec.declare("reference", "kind")
    rec.declare("reference", "kind", "trajectory")  # the same again: nothing happens
    with pytest.raises(ValueError, match="not 't'"):
        rec.declare("bad", "t")
    with pytest.raises(KeyError, match="no channel 'wind'"):
        rec["wind"]
    with pytest.raises(KeyError, match="no field"):
        rec.column("reference", "speed")


def test_round_trip_and_pickling():
    rec = Recorder({"wind": ("w_x", "w_y", "w_z"), "tracking": ("cross_track_m", "altitude_m")})
    for k in range(5):
        rec.log("wind", k, w_x=3.0 + 0.1 * k, w_y=-0.2 * k, w_z=0.0)
    rec.log("tracking", 0.5, cross_track_m=1.5, altitude_m=-2.0)
    rec.log("events", 1.0, what="odd", count=3)
    back = Recorder.from_dict(rec.to_dict())
    assert back.to_dict() == rec.to_dict() and back.channels == rec.channels
    assert back.fields("events") == ("t", "what", "count")
    again = pickle.loads(pickle.dumps(rec))
    assert again.to_dict() == rec.to_dict() and again.rows("wind") == rec.rows("wind")
    again.log("wind", 9.0, w_x=0.0, w_y=0.0, w_z=0.0)
    assert rec.size("wind") == 5  # a copy
    with pytest.raises(ValueError, match="'t' first"):
        Recorder.from_dict({"wind": {"w_x": [1.0]}})
    with pytest.raises(ValueError, match="different lengths"):
        Recorder.from_dict({"wind": {"t": [0.0, 1.0], "w_x": [1.0]}})


def test_the_report_reads_its_recorder():
    rep = AgentReport(agent=2)
    assert rep.recorder.channels == tuple(AGENT_CHANNELS)
    empty = (rep.nmpc_times_s, rep.nmpc_t, rep.guidance_times_s, rep.guidance_t, rep.replan_times_s, rep.replan_t,
             rep.correction_times_s, rep.correction_t, rep.corrections, rep.tracking, rep.wind_estimates,
             rep.references)
    assert all(v == [] for v in empty)
    assert (rep.nmpc_failures, rep.late_solves, rep.guidance_failures, rep.replan_failures) == (0, 0, 0, 0)
    rec = rep.recorder
    rec.log("nmpc", 0.0, solve_time_s=0.01, success=True, late=False)
    rec.log("nmpc", 1.0, solve_time_s=1.5, success=False, late=True)
    rec.log("nmpc", 2.0, solve_time_s=0.02, success=False, late=False)
    rec.log("guidance", 10.0, solve_time_s=0.3, success=False, scheduled=True)
    rec.log("replan", 10.0, solve_time_s=0.4, success=True)
    rec.log("correction", 10.0, solve_time_s=0.001, lambda_h=0.1, lambda_d=-0.2)
    rec.log("tracking", 0.0, cross_track_m=1.0, altitude_m=2.0)
    rec.log("wind", 1.0, w_x=3.1, w_y=0.2, w_z=0.0)
    traj = _Seq(5)
    rec.log("reference", 0.0, kind="assigned", trajectory=traj)
    assert rep.nmpc_times_s == [0.01, 1.5, 0.02] and rep.nmpc_t == [0.0, 1.0, 2.0]
    assert (rep.nmpc_failures, rep.late_solves, rep.guidance_failures, rep.replan_failures) == (2, 1, 1, 0)
    assert all(type(c) is int for c in (rep.nmpc_failures, rep.late_solves))
    assert rep.guidance_times_s == [0.3] and rep.guidance_t == [10.0]
    assert rep.replan_times_s == [0.4] and rep.replan_t == [10.0]
    assert rep.correction_times_s == [0.001] and rep.correction_t == [10.0]
    assert rep.corrections == [(10.0, 0.1, -0.2)] and rep.tracking == [(0.0, 1.0, 2.0)]
    assert rep.wind_estimates == [(1.0, 3.1, 0.2, 0.0)]
    assert rep.references == [(0.0, "assigned", traj)] and rep.references[0][2] is traj
    with pytest.raises(AttributeError):
        rep.nmpc_times_s = []  # read-only views
    back = pickle.loads(pickle.dumps(rep))
    assert back.agent == 2 and back.corrections == rep.corrections and back.late_solves == 1
    assert len(back.references) == 1 and len(back.references[0][2]) == 5


def test_amend_replaces_the_last_record_only():
    rec = Recorder({"nmpc": ("solve_time_s", "late")})
    with pytest.raises(ValueError, match="no record"):
        rec.amend("nmpc", late=True)
    rec.log("nmpc", 1.0, solve_time_s=0.1, late=False)
    rec.log("nmpc", 2.0, solve_time_s=0.2, late=False)
    rec.amend("nmpc", late=True)
    assert rec.column("nmpc", "late") == [False, True] and rec.column("nmpc", "solve_time_s") == [0.1, 0.2]
    with pytest.raises(ValueError, match="no fields"):
        rec.amend("nmpc", success=True)
