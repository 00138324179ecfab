"""Running a campaign on Ray: one task per run, every finished run stored at once.

The store is a directory::

    DIR/campaign.toml     the campaign file as given
    DIR/manifest.json     name, variants in order, scenarios, seeds, the engine
    DIR/runs/ID.parquet   one row per finished run (RUN_COLUMNS)
    DIR/landings/ID.parquet  its landings (LANDING_COLUMNS)
    DIR/stats.json, DIR/campaign.html   rebuilt from the parts (paraswarm campaign report)

A part is written to a hidden temporary name and renamed into place, the run's landings
before its run row, so a part that exists is complete, and a run whose row exists is
done: a second ``campaign run`` on the same directory skips it. Ctrl-C, or a killed
process, loses only the runs in flight.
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
from .execute import LANDING_COLUMNS, RUN_COLUMNS, _failed, fly_run
from .spec import CampaignSpec, RunSpec

__all__ = ["CampaignInterrupted", "CampaignResult", "ResultStore", "run_campaign"]

_STR = {"run_id", "scenario", "variant", "status", "error", "escalation_steps", "min_separation_pair",
        "noncooperative"}
_INT = {"seed", "attempts", "n_parafoils", "separation_violations", "solver_failures", "late_solves", "parafoil",
        "plan_pairs_within_ds", "agent_errors", "terminal_misses", "rejected_messages", "lost_messages",
        "separation_violations_healthy"}


def _schema(columns) -> pa.Schema:
    return pa.schema([(c, pa.string() if c in _STR else pa.int64() if c in _INT else pa.float64())
                      for c in columns])


RUN_SCHEMA = _schema(RUN_COLUMNS)
LANDING_SCHEMA = _schema(LANDING_COLUMNS)


class CampaignInterrupted(KeyboardInterrupt):
    """The campaign was interrupted; every run finished before is stored."""

    def __init__(self, done: int, total: int):
        super().__init__(f"interrupted: {done} of {total} runs stored")
        self.done, self.total = done, total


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
            runs += pq.read_table(p, schema=RUN_SCHEMA).to_pylist()
        for p in sorted(self.landings_dir.glob("*.parquet")) if self.landings_dir.exists() else []:
            if p.name[:-len(".parquet")] in ids:
                landings += pq.read_table(p, schema=LANDING_SCHEMA).to_pylist()
        return runs, landings


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did (plain data)."""

    out: Path
    total: int
    skipped: int
    flown: int
    failed: int
    wall_time_s: float
    workers: int
    engine: dict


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
            ray.init(num_cpus=workers or os.cpu_count() or 1, **kw)
        started = True
    cpus = int(ray.cluster_resources().get("CPU", 1))
    return started, cpus


def run_campaign(spec: CampaignSpec, out: "str | Path", workers: int | None = None, address: str | None = None,
                 resume: bool = True, progress: bool = True, spec_text: str | None = None) -> CampaignResult:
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

    Raises
    ------
    CampaignInterrupted
        On Ctrl-C: the runs in flight are cancelled, every finished run is stored.
    """
    from tqdm import tqdm

    ray = _ray()
    store = ResultStore(out)
    if resume:
        store.ensure()
    else:
        store.clear()
    if spec_text is not None:
        (store.out / "campaign.toml").write_text(spec_text, encoding="utf-8")
    runs = spec.runs()
    done = store.done_ids()
    todo = [r for r in runs if r.run_id not in done]
    wall0 = time.perf_counter()
    if not todo and (store.out / "manifest.json").is_file():  # nothing to fly: no Ray
        engine = json.loads((store.out / "manifest.json").read_text(encoding="utf-8"))["engine"]
        return CampaignResult(out=store.out, total=len(runs), skipped=len(runs), flown=0, failed=0,
                              wall_time_s=time.perf_counter() - wall0, workers=0, engine=engine)
    started, cpus = start_ray(workers, address)
    restore = _stop_on_sigterm()  # after ray.init, whose own SIGTERM handler would end the process at once
    limit = max(1, min(workers or cpus, cpus))
    engine = {"name": "ray", "version": ray.__version__, "workers": limit, "address": address or "local",
              "paraswarm": __version__}
    _write_manifest(store.out, spec, runs, engine)
    task = ray.remote(num_cpus=1, max_retries=1)(fly_run)
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", desc=spec.name, disable=not progress,
               dynamic_ncols=True)
    errors: list[float] = []
    failed = flown = 0
    queue = list(todo)
    inflight: dict = {}
    try:
        while queue or inflight:
            while queue and len(inflight) < limit:
                r = queue.pop(0)
                inflight[task.remote(r)] = r
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                r: RunSpec = inflight.pop(ref)
                try:
                    res = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker died twice (max_retries)
                    res = {"run": _failed(r, f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}", 2),
                           "landings": []}
                store.write(res)
                flown += 1
                failed += res["run"]["status"] == "failed"
                errors += [x["landing_error_m"] for x in res["landings"] if math.isfinite(x["landing_error_m"])]
                bar.set_postfix(failed=failed, median_m=f"{np.median(errors):.1f}" if errors else "-")
                bar.update(1)
    except KeyboardInterrupt:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise CampaignInterrupted(len(store.done_ids()), len(runs)) from None
    finally:
        bar.close()
        restore()
        if started:
            ray.shutdown()
    return CampaignResult(out=store.out, total=len(runs), skipped=len(runs) - len(todo), flown=flown, failed=failed,
                          wall_time_s=time.perf_counter() - wall0, workers=limit, engine=engine)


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


def _write_manifest(out: Path, spec: CampaignSpec, runs: list[RunSpec], engine: dict) -> None:
    data = {"name": spec.name, "variants": [{"name": v.name, "set": v.set} for v in spec.variants],
            "scenarios": [label for label, _ in spec.scenarios], "seeds": list(spec.seeds), "only": spec.only,
            "run_ids": [r.run_id for r in runs], "engine": engine}
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(data, indent=2), encoding="utf-8")
    os.replace(tmp, out / "manifest.json")
