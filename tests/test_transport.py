"""Transports (paraswarm.coordination.transport): the multi-process transport gives the
in-process replies; agent errors come back with their traceback."""

import pickle

import numpy as np
import pytest

from conftest import _specs
from paraswarm.coordination.messages import ControlRequest, LandingPointMsg, PriceRequest
from paraswarm.coordination.transport import (AgentError, InProcessTransport, MultiProcessTransport, RayTransport,
                                              make_transport)


def _exchange(transport, sc, ids):
    """Price, assign and one control step through ``transport``; every reply."""
    x = sc.initial_states()
    pts = sc.landing.points_array()
    rows = transport.map([(i, "price", PriceRequest(t=0.0, x=x[i], points=pts)) for i in ids])
    msgs = transport.map([(i, "assign", LandingPointMsg(agent=i, k=k, point=tuple(pts[k])))
                          for k, i in enumerate(ids)])
    cmds = transport.map([(i, "control", ControlRequest(t=0.0, x=x[i])) for i in ids])
    return rows, msgs, cmds


@pytest.mark.slow
def test_multiprocess_transport_gives_the_in_process_replies(sc):
    ids = [0, 3, 5]
    with InProcessTransport(_specs(sc, ids)) as tp:
        a = _exchange(tp, sc, ids)
    with MultiProcessTransport(_specs(sc, ids), workers=2) as tp:
        assert tp.workers == 2
        b = _exchange(tp, sc, ids)
    for ra, rb in zip(a[0], b[0]):
        assert ra.agent == rb.agent
        np.testing.assert_allclose(ra.second_order, rb.second_order, rtol=1e-10)
    for ma, mb in zip(a[1], b[1]):
        np.testing.assert_allclose(ma.solution.w, mb.solution.w, rtol=1e-9, atol=1e-12)
    for ca, cb in zip(a[2], b[2]):
        np.testing.assert_allclose(ca.u_lr, cb.u_lr)
    # every message crossed a process boundary, so it pickles; check the reply types do too
    for m in a[0] + a[1] + a[2]:
        assert type(pickle.loads(pickle.dumps(m))) is type(m)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_ray_transport_gives_the_in_process_replies(sc, ray):
    """Agents as Ray actors (the transport of --address) reply as in this process; an
    agent's bug comes back with its traceback; closing kills the actors but leaves the
    Ray it found running."""
    ids = [0, 3]
    with InProcessTransport(_specs(sc, ids)) as tp:
        a = _exchange(tp, sc, ids)
    with RayTransport(_specs(sc, ids), workers=2) as tp:
        assert tp.workers == 2 and tp.name == "ray"
        b = _exchange(tp, sc, ids)
        with pytest.raises(AgentError, match="agent 1 failed in control"):
            tp.map([(0, "control", ControlRequest(t=0.0, x=np.zeros(3)))])
    for ra, rb in zip(a[0], b[0]):
        np.testing.assert_allclose(ra.second_order, rb.second_order, rtol=1e-10)
    for ma, mb in zip(a[1], b[1]):
        np.testing.assert_allclose(ma.solution.w, mb.solution.w, rtol=1e-9, atol=1e-12)
    for ca, cb in zip(a[2], b[2]):
        np.testing.assert_allclose(ca.u_lr, cb.u_lr)
    assert ray.is_initialized()


@pytest.mark.parametrize("kind", ["inprocess", pytest.param("multiprocess", marks=pytest.mark.slow)])
def test_an_agent_bug_comes_back_with_its_traceback(sc, kind):
    specs = _specs(sc, [0])
    tp = InProcessTransport(specs) if kind == "inprocess" else MultiProcessTransport(specs)
    with tp:
        with pytest.raises(AgentError, match="agent 1 failed in control") as info:
            tp.call(0, "control", ControlRequest(t=0.0, x=sc.initial_states()[0]))  # no reference yet
        assert "Traceback" in str(info.value)
        with pytest.raises(AgentError, match="unknown agent method"):
            tp.call(0, "solve_everything", None)


def test_make_transport_rejects_negative_jobs(sc):
    with pytest.raises(ValueError, match="jobs must be >= 0"):
        make_transport(_specs(sc, [0]), -1)
