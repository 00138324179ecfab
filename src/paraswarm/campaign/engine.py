"""Running a campaign on Ray: one task per run, every finished run stored at once.

The store is a directory::

    DIR/campaign.toml     the campaign file as given
    DIR/manifest.json     name, variants in order, scenarios, seeds, the run ids, the engine,
                          the program (provenance) and the Ray nodes
    DIR/runs/ID.parquet   one row per finished run (RUN_COLUMNS)
    DIR/landings/ID.parquet  its landings (LANDING_COLUMNS)
    DIR/stats.json, DIR/campaign.html   rebuilt from the parts (paraswarm campaign report)

A part is written to a hidden temporary name and renamed into place, the run's landings
before its run row, so a part that exists is complete, and a run whose row exists is
done: a second ``campaign run`` on the same directory skips it (``retry_failed`` also
re-flies the runs stored as failed). Ctrl-C, or a killed process, loses only the runs in
flight.

Two kinds of failure are told apart. A flight that raised is the program's failure: the
run is stored with ``status = "failed"`` and its error. A run the engine lost (its node,
its worker process or the object store died: Ray's system errors) is not stored: it is
submitted again while the cluster has CPUs; one lost on every one of its
:data:`ENGINE_ATTEMPTS` while the cluster stayed up kills its own worker and is stored
failed (:data:`LOST_BY_ENGINE`). When the Ray runtime itself is gone (this machine's raylet died, the connection to the
cluster was lost, no node with a CPU is left) the campaign stops at once with
:class:`CampaignEngineLost`, every finished run stored; the same command again resumes.
A worker with another program than the campaign's stops it with
:class:`CampaignCodeMismatch`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .. import __version__
from .execute import LANDING_COLUMNS, PROVENANCE_COLUMNS, RUN_COLUMNS, _failed, fly_run
from .spec import CampaignSpec, RunSpec

__all__ = ["CampaignCodeMismatch", "CampaignEngineLost", "CampaignInterrupted", "CampaignResult", "ENGINE_ATTEMPTS",
           "LOST_BY_ENGINE", "ResultStore", "run_campaign"]

#: Times a run is submitted in all while the engine loses it (a node or worker dying under it).
ENGINE_ATTEMPTS = 3

#: The error of a run lost on every one of its :data:`ENGINE_ATTEMPTS` while the cluster
#: stayed up: the run kills its worker (stored failed; ``--retry-failed`` flies it again).
LOST_BY_ENGINE = "LostOnEveryAttempt"

#: Seconds between two checks of the cluster while no run ends.
_HEALTH_PERIOD_S = 10.0


_STR = {"run_id", "scenario", "variant", "status", "error", "escalation_steps", "min_separation_pair",
        "noncooperative", *(c for c in PROVENANCE_COLUMNS if c != "git_dirty")}
_BOOL = {"git_dirty"}
_INT = {"seed", "attempts", "n_parafoils", "separation_violations", "solver_failures", "late_solves", "parafoil",
        "plan_pairs_within_ds", "agent_errors", "terminal_misses", "rejected_messages", "lost_messages",
        "separation_violations_healthy", "advisories"}


def _schema(columns) -> pa.Schema:
    return pa.schema([(c, pa.string() if c in _STR else pa.int64() if c in _INT else pa.bool_() if c in _BOOL
                       else pa.float64()) for c in columns])


RUN_SCHEMA = _schema(RUN_COLUMNS)
LANDING_SCHEMA = _schema(LANDING_COLUMNS)


class CampaignInterrupted(KeyboardInterrupt):
    """The campaign was interrupted; every run finished before is stored."""

    def __init__(self, done: int, total: int):
        super().__init__(f"interrupted: {done} of {total} runs stored")
        self.done, self.total = done, total


class CampaignEngineLost(RuntimeError):
    """The Ray runtime flying the campaign is gone; every run finished before is stored,
    the runs in flight are lost (not stored) and fly again when the campaign resumes.

    Attributes
    ----------
    reason : str
        What was lost, with Ray's error.
    stored, total : int
        Runs stored in the directory, and in the campaign.
    lost : int
        Runs that were in flight.
    """

    def __init__(self, reason: str, stored: int, total: int, lost: int):
        super().__init__(f"the Ray runtime was lost ({reason}): {stored} of {total} runs stored, {lost} in flight "
                         f"lost (not stored), {total - stored} to fly")
        self.reason, self.stored, self.total, self.lost = reason, stored, total, lost


class CampaignCodeMismatch(RuntimeError):
    """A worker runs another version of the package than the campaign (another version
    installed on a node, or the source edited while the campaign runs): nothing is stored
    for it, every finished run is.

    Attributes
    ----------
    node_id, worker_code, campaign_code : str
    """

    def __init__(self, node_id: str, worker_code: str, campaign_code: str):
        super().__init__(f"a worker on Ray node {node_id or '?'} runs paraswarm source {worker_code}, the campaign "
                         f"{campaign_code}: install the same code on every node and leave the source unchanged "
                         "while a campaign runs")
        self.node_id, self.worker_code, self.campaign_code = node_id, worker_code, campaign_code


def _engine_error_names() -> frozenset[str]:
    """The names of Ray's errors that are the engine's, not the flight's."""
    import inspect

    exc = _ray().exceptions
    return frozenset(n for n, c in inspect.getmembers(exc, inspect.isclass)
                     if issubclass(c, exc.RayError) and not issubclass(c, _program_errors()))


def _program_errors() -> tuple:
    """Ray's errors that carry the task's own failure (the flight's code raised)."""
    exc = _ray().exceptions
    return (exc.RayTaskError, exc.UserCodeException, exc.UnserializableException, exc.CrossLanguageError)


def _runtime_gone(err: BaseException) -> bool:
    """Whether ``err`` says this process has lost its Ray runtime (not just a node)."""
    exc = _ray().exceptions
    return isinstance(err, (exc.LocalRayletDiedError, exc.RpcError, ConnectionError))


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {' '.join(str(err).split())[:300]}"


def _read_part(path: Path, schema: pa.Schema) -> list[dict]:
    """A stored part as rows of ``schema``; columns the part lacks read as null."""
    table = pq.read_table(path)
    cols = {n: table.column(n) if n in table.column_names else pa.nulls(table.num_rows, schema.field(n).type)
            for n in schema.names}
    return pa.table(cols).cast(schema).to_pylist()


class ResultStore:
    """The Parquet parts of a campaign directory (see the module docstring)."""

    def __init__(self, out: "str | Path"):
        self.out = Path(out)
        self.runs_dir = self.out / "runs"
        self.landings_dir = self.out / "landings"

    def ensure(self) -> None:
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.landings_dir.mkdir(parents=True, exist_ok=True)

    def clear(self) -> None:
        """Remove every stored part (``--no-resume``)."""
        for d in (self.runs_dir, self.landings_dir):
            if d.exists():
                shutil.rmtree(d)
        self.ensure()

    def done_ids(self) -> set[str]:
        """The ids of the runs stored."""
        if not self.runs_dir.exists():
            return set()
        return {p.name[:-len(".parquet")] for p in self.runs_dir.glob("*.parquet")}

    def to_fly(self, ids: list[str], retry_failed: bool = False) -> list[str]:
        """Of ``ids``, those a campaign run flies: no stored row; a stored failed row whose
        error names one of Ray's system errors (an engine failure, not the flight's); with
        ``retry_failed``, also every run stored as failed."""
        done = self.done_ids()
        engine = None
        out = []
        for i in ids:
            if i not in done:
                out.append(i)
                continue
            row = pq.read_table(self.runs_dir / f"{i}.parquet", columns=["status", "error"]).to_pylist()[0]
            if row["status"] != "failed":
                continue
            if engine is None:
                engine = _engine_error_names()
            if retry_failed or (row["error"] or "").split(":", 1)[0] in engine:
                out.append(i)
        return out

    @staticmethod
    def _write(path: Path, rows: list[dict], schema: pa.Schema) -> None:
        table = pa.Table.from_pylist([{c: r.get(c) for c in schema.names} for r in rows], schema=schema)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)

    def write(self, result: dict) -> None:
        """Store one run: its landings, then its row (the row marks the run done)."""
        run_id = result["run"]["run_id"]
        if result["landings"]:
            self._write(self.landings_dir / f"{run_id}.parquet", result["landings"], LANDING_SCHEMA)
        self._write(self.runs_dir / f"{run_id}.parquet", [result["run"]], RUN_SCHEMA)

    def read(self) -> tuple[list[dict], list[dict]]:
        """Every stored run row, and the landing rows of stored runs, as dicts."""
        runs, landings = [], []
        ids = self.done_ids()
        for p in sorted(self.runs_dir.glob("*.parquet")) if self.runs_dir.exists() else []:
            runs += _read_part(p, RUN_SCHEMA)
        for p in sorted(self.landings_dir.glob("*.parquet")) if self.landings_dir.exists() else []:
            if p.name[:-len(".parquet")] in ids:
                landings += _read_part(p, LANDING_SCHEMA)
        return runs, landings


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did (plain data).

    Attributes
    ----------
    out : Path
    total, skipped, flown, failed : int
        Runs in the campaign, already stored, flown and stored now, of those failed.
    engine_retries : int
        Runs submitted again after the engine lost them.
    wall_time_s : float
    workers : int
    engine : dict
    """

    out: Path
    total: int
    skipped: int
    flown: int
    failed: int
    wall_time_s: float
    workers: int
    engine: dict
    engine_retries: int = 0


def _ray():
    import ray

    return ray


def start_ray(workers: int | None = None, address: str | None = None) -> tuple[bool, int]:
    """Use the Ray already started in this process, join ``address``, or start a local
    Ray with ``workers`` CPUs (default: the machine's cores), dashboard off. Returns
    ``(started here, CPUs available)``."""
    ray = _ray()
    started = False
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
        if address:
            ray.init(address=address, **kw)
        else:
            # "local": a new Ray of this process even where `ray start` left a cluster running here
            ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, **kw)
        started = True
    cpus = int(ray.cluster_resources().get("CPU", 1))
    return started, cpus


def _ask_cluster(timeout_s: float = 30.0) -> list[dict] | None:
    """``ray.nodes()``, or None where the cluster does not answer within ``timeout_s``
    (its head, or this machine's raylet, is gone)."""
    import threading

    box: dict = {}

    def ask():
        try:
            box["nodes"] = _ray().nodes()
        except Exception:  # noqa: BLE001 - any failure to answer is the runtime's
            pass

    t = threading.Thread(target=ask, daemon=True)
    t.start()
    t.join(timeout_s)
    return box.get("nodes")


def _cluster_cpus() -> float | None:
    """The CPUs of the cluster's live nodes, or None where the cluster does not answer."""
    nodes = _ask_cluster()
    return None if nodes is None else sum(n["Resources"].get("CPU", 0.0) for n in nodes if n.get("Alive"))


def _nodes() -> dict:
    """The cluster's nodes: id -> address, CPUs, alive (empty where it does not answer)."""
    return {n["NodeID"]: {"address": n.get("NodeManagerAddress", ""), "cpus": n["Resources"].get("CPU", 0.0),
                          "alive": bool(n.get("Alive"))} for n in _ask_cluster(10.0) or []}


def run_campaign(spec: CampaignSpec, out: "str | Path", workers: int | None = None, address: str | None = None,
                 resume: bool = True, progress: bool = True, spec_text: str | None = None,
                 retry_failed: bool = False) -> CampaignResult:
    """Fly every run of ``spec`` not yet stored in ``out`` on Ray and store each as it ends.

    Parameters
    ----------
    spec : CampaignSpec
    out : path
        The campaign directory.
    workers : int, optional
        Runs at once (a local Ray's CPUs; with a Ray already running or ``address``,
        the most tasks in flight). Default: every core.
    address : str, optional
        An existing Ray cluster to join (``ray.init(address=...)``).
    resume : bool
        Skip the runs already stored (default); False removes them first.
    progress : bool
        A progress bar on standard error.
    spec_text : str, optional
        The campaign file's text, kept as ``campaign.toml``.
    retry_failed : bool
        Also fly again the runs stored as failed (their rows are replaced).

    Raises
    ------
    CampaignInterrupted
        On Ctrl-C: the runs in flight are cancelled, every finished run is stored.
    CampaignEngineLost
        The Ray runtime is gone (see the module docstring): every finished run is stored.
    """
    from tqdm import tqdm

    from ..provenance import provenance

    ray = _ray()
    store = ResultStore(out)
    if resume:
        store.ensure()
    else:
        store.clear()
    if spec_text is not None:
        (store.out / "campaign.toml").write_text(spec_text, encoding="utf-8")
    runs = spec.runs()
    by_id = {r.run_id: r for r in runs}
    todo = [by_id[i] for i in store.to_fly(list(by_id), retry_failed)]
    wall0 = time.perf_counter()
    program = provenance()
    if not todo:  # nothing to fly: no Ray
        path = store.out / "manifest.json"
        old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        engine = old.get("engine") or {"name": "ray", "version": "", "workers": 0, "address": address or "local",
                                       "paraswarm": __version__}
        _write_manifest(store.out, spec, runs, engine, program, old.get("nodes", {}))
        return CampaignResult(out=store.out, total=len(runs), skipped=len(runs), flown=0, failed=0,
                              wall_time_s=time.perf_counter() - wall0, workers=0, engine=engine)
    started, cpus = start_ray(workers, address)
    restore = _stop_on_sigterm()  # after ray.init, whose own SIGTERM handler would end the process at once
    limit = max(1, min(workers or cpus, cpus))
    engine = {"name": "ray", "version": ray.__version__, "workers": limit, "address": address or "local",
              "paraswarm": __version__}
    nodes = _nodes()
    _write_manifest(store.out, spec, runs, engine, program, nodes)
    task = ray.remote(num_cpus=1, max_retries=0)(fly_run)  # the engine's failures are retried here
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", desc=spec.name, disable=not progress,
               dynamic_ncols=True)
    errors: list[float] = []
    failed = flown = retried = 0
    queue = list(todo)
    lost_by_engine: dict[str, int] = {}
    inflight: dict = {}

    def stored() -> int:
        return len(store.done_ids() & by_id.keys())

    def lost(reason: str):
        for ref in inflight:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - the runtime is gone already
                pass
        return CampaignEngineLost(reason, stored(), len(runs), len(inflight))

    try:
        while queue or inflight:
            try:
                while queue and len(inflight) < limit:
                    r = queue.pop(0)
                    inflight[task.remote(r)] = r
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=_HEALTH_PERIOD_S)
            except (ray.exceptions.RayError, ConnectionError) as exc:  # submitting or waiting failed
                raise lost(_one_line(exc)) from None
            if not ready:  # a period without a run ending: is the cluster still there?
                cpus_now = _cluster_cpus()
                if cpus_now is None:
                    raise lost("the cluster does not answer") from None
                if cpus_now < 1:
                    raise lost("no node with a CPU is left in the cluster") from None
                continue
            for ref in ready:
                r: RunSpec = inflight.pop(ref)
                try:
                    res = ray.get(ref)
                except _program_errors() as exc:  # the task raised outside the flight's own handling
                    res = {"run": _failed(r, _one_line(exc), 1), "landings": []}
                except ray.exceptions.RayError as exc:
                    if _runtime_gone(exc):
                        inflight[ref] = r  # counted among the lost
                        raise lost(_one_line(exc)) from None
                    n = lost_by_engine[r.run_id] = lost_by_engine.get(r.run_id, 0) + 1
                    cpus_now = _cluster_cpus()
                    if cpus_now is None or cpus_now < 1:
                        inflight[ref] = r
                        raise lost(f"{_one_line(exc)}; then "
                                   f"{'the cluster did not answer' if cpus_now is None else 'no node with a CPU'}"
                                   ) from None
                    if n < ENGINE_ATTEMPTS:
                        queue.insert(0, r)  # again, on whatever node has room
                        retried += 1
                        bar.set_postfix(failed=failed, engine_retries=retried)
                        continue
                    # lost on every attempt while the cluster stayed up: the run itself kills its
                    # worker (a crash in compiled code, memory): its own failure
                    res = {"run": _failed(r, f"{LOST_BY_ENGINE}: lost {n} times, the last {_one_line(exc)}", n),
                           "landings": []}
                if res.get("code_mismatch"):
                    inflight[ref] = r
                    for other in inflight:
                        ray.cancel(other, force=True)
                    raise CampaignCodeMismatch(res["code_mismatch"]["node_id"], res["code_mismatch"]["code_hash"],
                                               r.code)
                store.write(res)
                flown += 1
                failed += res["run"]["status"] == "failed"
                errors += [x["landing_error_m"] for x in res["landings"] if math.isfinite(x["landing_error_m"])]
                bar.set_postfix(failed=failed, median_m=f"{np.median(errors):.1f}" if errors else "-")
                bar.update(1)
    except KeyboardInterrupt:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise CampaignInterrupted(stored(), len(runs)) from None
    finally:
        bar.close()
        restore()
        _write_manifest(store.out, spec, runs, engine, program, {**nodes, **_nodes()})
        if started:
            try:
                ray.shutdown()
            except Exception:  # noqa: BLE001 - shutting down a runtime that is gone
                pass
    return CampaignResult(out=store.out, total=len(runs), skipped=len(runs) - len(todo), flown=flown, failed=failed,
                          wall_time_s=time.perf_counter() - wall0, workers=limit, engine=engine,
                          engine_retries=retried)


def _stop_on_sigterm():
    """Make SIGTERM stop the campaign as Ctrl-C does (in the main thread); returns the
    function that restores the previous handler."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    return lambda: signal.signal(signal.SIGTERM, previous)


def _write_manifest(out: Path, spec: CampaignSpec, runs: list[RunSpec], engine: dict, program: dict,
                    nodes: dict) -> None:
    data = {"name": spec.name, "variants": [{"name": v.name, "set": v.set} for v in spec.variants],
            "scenarios": [label for label, _ in spec.scenarios], "seeds": list(spec.seeds), "only": spec.only,
            "run_ids": [r.run_id for r in runs], "engine": engine, "program": program, "nodes": nodes}
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(data, indent=2), encoding="utf-8")
    os.replace(tmp, out / "manifest.json")
