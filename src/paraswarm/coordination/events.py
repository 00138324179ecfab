"""The run's event log: conflicts, replans, failures, late solves, touchdowns.

Each event is a flat dict with ``t`` (simulation time, s) and ``type``; with a path the
log is also written as JSON lines as it happens (flushed per line), so an interrupted
run keeps every event up to the interruption.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..jsonutil import clean_json

__all__ = ["EventLog"]


class EventLog:
    """Collect events in memory and, optionally, append them to a JSONL file.

    Parameters
    ----------
    path : path, optional
        ``events.jsonl`` to write (truncated at start).
    """

    def __init__(self, path: "str | Path | None" = None):
        self.events: list[dict] = []
        self._fh = open(path, "w", encoding="utf-8") if path is not None else None

    def emit(self, type: str, t: float, **fields) -> dict:  # noqa: A002 - the event's field name
        """Record one event and return it."""
        ev = {"t": round(float(t), 6), "type": type, **fields}
        self.events.append(ev)
        if self._fh is not None:
            self._fh.write(json.dumps(clean_json(ev)) + "\n")
            self._fh.flush()
        return ev

    def count(self, type: str) -> int:  # noqa: A002
        return sum(1 for e in self.events if e["type"] == type)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
