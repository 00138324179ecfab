"""How the coordinator reaches its agents: in one process, or one long-lived worker each.

A transport delivers a batch of requests (``(agent, method, message)``) and returns the
replies in the same order. :class:`InProcessTransport` calls the agents one after the
other; :class:`MultiProcessTransport` hosts the agents in long-lived worker processes
(one per agent by default, ``workers`` to share fewer among them), so the requests of
one batch (the pricing of every agent, their guidance re-plans, their NMPC solves) are
really solved in parallel. :class:`RayTransport` hosts them in Ray actors, on this
machine or on the nodes of a Ray cluster (``address``), so that one drop can be larger
than a machine. Only :mod:`~paraswarm.coordination.messages` cross it.

A solver failure is an ordinary reply (the agents report it in the message); an
exception raised inside an agent comes back as :class:`AgentError` with the agent's
traceback: raised by :meth:`Transport.map`, or with ``errors="return"`` put in the
failed call's place among the replies (the closed loop handles it there). A link that
loses or delays replies (beyond the paper) puts an :class:`Undelivered` in the place of
each reply it did not deliver with its batch, and hands the late ones over through
:meth:`Transport.arrivals`; the transports here deliver every reply with its batch.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
import traceback
from abc import ABC, abstractmethod
from dataclasses import dataclass

from .agent import Agent, AgentSpec

__all__ = ["METHODS", "AgentError", "InProcessTransport", "Undelivered", "MultiProcessTransport", "RayTransport", "Transport",
           "make_transport"]

#: The agent methods a transport may call (one per message type).
METHODS = ("price", "assign", "impose", "glide", "guidance", "replan", "control", "overrun", "report")


class AgentError(RuntimeError):
    """An exception raised inside an agent (with the agent's own traceback)."""

    def __init__(self, agent: int, method: str, message: str, remote_traceback: str = ""):
        super().__init__(f"agent {agent + 1} failed in {method}: {message}\n{remote_traceback}")
        self.agent, self.method, self.remote_traceback = agent, method, remote_traceback


@dataclass(frozen=True)
class Undelivered:
    """A reply that did not reach the coordinator with its batch (beyond the paper):
    lost (``delay_s`` None), or on its way and arriving ``delay_s`` later (then through
    :meth:`Transport.arrivals`)."""

    agent: int
    method: str
    delay_s: float | None = None


def _dispatch(agents: dict, agent: int, method: str, msg):
    if method not in METHODS:
        raise ValueError(f"unknown agent method {method!r}; one of {', '.join(METHODS)}")
    return getattr(agents[agent], method)(msg)


class Transport(ABC):
    """The coordinator's view of its agents."""

    n: int
    setup_time_s: float = 0.0

    @abstractmethod
    def map(self, calls: list[tuple[int, str, object]], errors: str = "raise") -> list:
        """Deliver every ``(agent, method, message)`` and return the replies in order.

        ``errors``: ``"raise"`` raises the first :class:`AgentError` after every call of
        the batch was made; ``"return"`` puts each one in its call's place instead.
        """

    def call(self, agent: int, method: str, msg=None):
        """One request, one reply."""
        return self.map([(agent, method, msg)])[0]

    def arrivals(self, t: float) -> list:
        """The replies that arrived late (after an :class:`Undelivered` stood for them)
        by time ``t``, s, in the order sent; none on a link that delivers every reply
        with its batch."""
        return []

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the agents (workers)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class InProcessTransport(Transport):
    """All agents in this process, called one after the other."""

    name = "in-process"

    def __init__(self, specs: list[AgentSpec]):
        t0 = time.perf_counter()
        self.agents = {s.agent: Agent(s) for s in specs}
        self.n = len(self.agents)
        self.workers = 1
        self.setup_time_s = time.perf_counter() - t0

    def map(self, calls, errors: str = "raise"):
        _check_errors(errors)
        out = []
        for agent, method, msg in calls:
            try:
                out.append(_dispatch(self.agents, agent, method, msg))
            except Exception as exc:  # an agent's exception, with its traceback
                err = AgentError(agent, method, f"{type(exc).__name__}: {exc}", traceback.format_exc())
                if errors == "raise":
                    raise err from exc
                out.append(err)
        return out


def _check_errors(errors: str) -> None:
    if errors not in ("raise", "return"):
        raise ValueError(f"Transport.map: errors must be 'raise' or 'return', got {errors!r}")


def _run_batch(agents: dict, batch: list) -> list:
    """A worker's replies to a batch: ``("ok", reply)`` or ``("error", message, traceback)``."""
    replies = []
    for agent, method, msg in batch:
        try:
            replies.append(("ok", _dispatch(agents, agent, method, msg)))
        except Exception as exc:
            replies.append(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
    return replies


class _WorkerTransport(Transport):
    """Agents spread over workers, agent ``i`` on worker ``i mod workers``; a batch is
    split by worker, every worker's part is sent before any reply is read."""

    _home: dict[int, int]

    def _send(self, w: int, batch: list):
        """Start worker ``w`` on ``batch``; returns what :meth:`_receive` takes."""
        raise NotImplementedError

    def _receive(self, w: int, handle) -> list:
        """Worker ``w``'s replies (:func:`_run_batch`) to the batch ``handle`` stands for."""
        raise NotImplementedError

    def map(self, calls, errors: str = "raise"):
        _check_errors(errors)
        batches: dict[int, list] = {}
        slots: dict[int, list[int]] = {}
        for k, (agent, method, msg) in enumerate(calls):
            w = self._home[agent]
            batches.setdefault(w, []).append((agent, method, msg))
            slots.setdefault(w, []).append(k)
        handles = {w: self._send(w, batch) for w, batch in batches.items()}
        out = [None] * len(calls)
        failed = []
        for w, handle in handles.items():
            for k, reply in zip(slots[w], self._receive(w, handle)):
                if reply[0] == "ok":
                    out[k] = reply[1]
                else:
                    out[k] = AgentError(calls[k][0], calls[k][1], reply[1], reply[2])
                    failed.append(out[k])
        if failed and errors == "raise":
            raise failed[0]
        return out


def _worker_main(conn, specs: list[AgentSpec]) -> None:  # pragma: no cover - runs in the worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the coordinator's to handle
    try:
        agents = {s.agent: Agent(s) for s in specs}
        conn.send(("ready", None))
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        return
    while True:
        try:
            batch = conn.recv()
        except EOFError:
            return
        if batch is None:
            return
        conn.send(_run_batch(agents, batch))


class MultiProcessTransport(_WorkerTransport):
    """Agents hosted by long-lived worker processes (``spawn``ed: CasADi and IPOPT are
    not fork-safe), agent ``i`` on worker ``i mod workers``.

    Parameters
    ----------
    specs : list of AgentSpec
    workers : int, optional
        Number of worker processes (default: one per agent).
    """

    name = "multi-process"

    def __init__(self, specs: list[AgentSpec], workers: int | None = None):
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.n = len(specs)
        self.workers = min(self.n, workers or self.n)
        t0 = time.perf_counter()
        ctx = mp.get_context("spawn")
        self._home = {s.agent: k % self.workers for k, s in enumerate(specs)}
        self._conns, self._procs = [], []
        for w in range(self.workers):
            parent, child = ctx.Pipe()
            mine = [s for s in specs if self._home[s.agent] == w]
            p = ctx.Process(target=_worker_main, args=(child, mine), name=f"paraswarm-agent-{w}", daemon=True)
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)
        for w in range(self.workers):
            reply = self._recv(w, "start-up")
            if reply[0] != "ready":
                self.close()
                raise AgentError(w, "start-up", reply[1], reply[2])
        self.setup_time_s = time.perf_counter() - t0

    def _recv(self, w: int, what: str):
        try:
            return self._conns[w].recv()
        except (EOFError, ConnectionResetError) as exc:
            code = self._procs[w].exitcode
            raise RuntimeError(f"agent worker {w} exited during {what} (exit code {code})") from exc

    def _send(self, w: int, batch: list):
        self._conns[w].send(batch)

    def _receive(self, w: int, handle) -> list:
        return self._recv(w, "a request")

    def close(self) -> None:
        for c in self._conns:
            try:
                c.send(None)
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        for c in self._conns:
            c.close()
        self._conns, self._procs = [], []


class _AgentHost:
    """A Ray actor's body: some agents, and batches of requests to them."""

    def __init__(self, specs: list[AgentSpec]):
        self.agents = {s.agent: Agent(s) for s in specs}

    def ready(self) -> bool:
        return True

    def run(self, batch: list) -> list:
        return _run_batch(self.agents, batch)


class RayTransport(_WorkerTransport):
    """Agents hosted by long-lived Ray actors, agent ``i`` on actor ``i mod workers``.

    Uses the Ray already started in this process; otherwise joins the cluster at
    ``address`` (``ray.init(address=...)``), or starts a local Ray, and shuts down on
    :meth:`close` what it started. Each actor takes one CPU.

    Parameters
    ----------
    specs : list of AgentSpec
    workers : int, optional
        Number of actors (default: one per agent).
    address : str, optional
        A Ray cluster's address.
    """

    name = "ray"

    def __init__(self, specs: list[AgentSpec], workers: int | None = None, address: str | None = None):
        import logging

        import ray

        if workers is not None and workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        t0 = time.perf_counter()
        self._started = False
        if not ray.is_initialized():
            kw = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
            ray.init(address=address or "local", **kw)
            self._started = True
        self._ray = ray
        self.n = len(specs)
        self.workers = min(self.n, workers or self.n)
        self._home = {s.agent: k % self.workers for k, s in enumerate(specs)}
        host = ray.remote(num_cpus=1)(_AgentHost)
        self._actors = [host.remote([s for s in specs if self._home[s.agent] == w]) for w in range(self.workers)]
        try:
            ray.get([a.ready.remote() for a in self._actors])
        except Exception as exc:
            self.close()
            raise AgentError(0, "start-up", f"{type(exc).__name__}: {exc}") from exc
        self.setup_time_s = time.perf_counter() - t0

    def _send(self, w: int, batch: list):
        return self._actors[w].run.remote(batch)

    def _receive(self, w: int, handle) -> list:
        return self._ray.get(handle)

    def close(self) -> None:
        for a in getattr(self, "_actors", []):
            try:
                self._ray.kill(a)
            except Exception:  # noqa: BLE001 - an actor already gone
                pass
        self._actors = []
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


def make_transport(specs: list[AgentSpec], jobs: int = 1, address: str | None = None) -> Transport:
    """In-process for ``jobs == 1``; otherwise ``jobs`` worker processes (``jobs == 0``:
    one per agent); with a Ray ``address``, that many Ray actors on that cluster."""
    if jobs < 0:
        raise ValueError(f"jobs must be >= 0 (0: one worker per agent), got {jobs}")
    if address:
        return RayTransport(specs, workers=None if jobs == 0 else jobs, address=address)
    if jobs == 1:
        return InProcessTransport(specs)
    return MultiProcessTransport(specs, workers=None if jobs == 0 else jobs)
