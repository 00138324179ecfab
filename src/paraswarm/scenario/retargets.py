"""Landing points closed or moved during the flight: ``[[retarget]]`` tables and the
alternate points of ``landing.alternates`` (beyond the paper, whose drop zone does not
change)::

    [landing]
    alternates = [[-400.0, 0.0]]   # safe points outside the area, used when nothing else will do

    [[retarget]]
    at_s = 60.0          # the coordinator learns of it at the first control time from at_s
    point = 1            # 1-based index of landing.points
    action = "close"     # or "move", with to = [x, y] inside the landing area

A ``close`` takes the point out of the allocation from ``at_s``; a ``move`` puts it at
``to`` from ``at_s`` (open again if it was closed). The coordinator's answer is
:mod:`paraswarm.coordination.retarget`. :func:`parse_retargets` and
:func:`parse_alternates` validate the tables at the boundary (one line naming the
field); :func:`retarget_table` writes them back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from ..fields import declare, document
from .declared import TableReader, file_fields

__all__ = ["RETARGET_ACTIONS", "RetargetSpec", "parse_alternates", "parse_retargets", "retarget_table"]

#: What a ``[[retarget]]`` table does to its point.
RETARGET_ACTIONS = ("close", "move")


@document
@dataclass(frozen=True)
class RetargetSpec:
    """A landing point closed or moved at a given time (``[[retarget]]``; beyond the paper)."""

    at_s: float = declare(doc="when the change takes effect: the coordinator re-allocates at the first control "
                              "time from it", unit="s", ge=0.0)
    point: int = declare(doc="the landing point changed: its 1-based index in landing.points", unit="", ge=1)
    action: str = declare("close", "close: the point takes no vehicle from at_s; move: it lies at `to` from at_s "
                                   "(open again if it was closed)", "", choices=RETARGET_ACTIONS)
    to_spec: Any = declare(None, "action = move: the point's new position inside the landing area; with an "
                                 "[origin] it may be { lat, lon } (deg)", "m", key="to", custom=True,
                           shape="[x, y] or { lat, lon }", axes=("x", "y"))
    to: tuple = declare((), "the new position in ground coordinates (action = move)", "m", derived="retarget.to")

    def to_dict(self) -> dict:
        """The event as its table (``to`` as written)."""
        out = {"at_s": self.at_s, "point": self.point, "action": self.action}
        if self.action == "move":
            out["to"] = self.to_spec
        return out


def _xy(r: TableReader, v, path: str, geo: Callable) -> tuple[float, float]:
    """A point ``[x, y]`` (m) or, through ``geo(v, path)``, ``{ lat, lon }``."""
    if isinstance(v, dict):
        return tuple(float(c) for c in geo(v, path))
    if not isinstance(v, list) or len(v) != 2:
        raise r.fail(path, f"expected [x, y] in m or {{ lat, lon }} in deg, got {v!r}")
    return r.vector(v, path, 2, file_fields(RetargetSpec)["to"])


def parse_alternates(r: TableReader, spec, geo: Callable) -> tuple[tuple[float, float], ...]:
    """``landing.alternates``: a list of ``[x, y]`` (or ``{ lat, lon }`` read by ``geo``),
    anywhere in the ground frame; ``()`` without it."""
    if spec is None or spec == ():
        return ()
    if not isinstance(spec, list):
        raise r.fail("landing.alternates", f"expected a list [[x, y], ...] in m, got {spec!r}")
    return tuple(_xy(r, v, f"landing.alternates[{k + 1}]", geo) for k, v in enumerate(spec))


def parse_retargets(r: TableReader, tables, points, center, area_radius: float, alternates, n: int,
                    geo: Callable) -> tuple[RetargetSpec, ...]:
    """Validate ``[[retarget]]`` tables (or one ``[retarget]`` table) for a scenario of
    ``n`` parafoils with landing ``points`` inside the area of ``area_radius`` about
    ``center`` and the ``alternates``.

    Each given field is checked against its declaration first, then the required ones;
    then across fields: ``point`` within ``landing.points``, ``to`` given exactly for a
    move and inside the area, and, taking the events in time order, never fewer open
    points and alternates than parafoils.

    Raises
    ------
    ScenarioError
        The first problem, naming ``retarget[k].field`` (``retarget.field`` for one table).
    """
    if tables is None:
        return ()
    single = isinstance(tables, dict)
    if single:
        tables = [tables]
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise r.fail("retarget", "expected [[retarget]] tables (at_s, point, action)")
    keys = file_fields(RetargetSpec)
    out = []
    for k, t in enumerate(tables):
        pre = "retarget." if single else f"retarget[{k + 1}]."
        r.unknown(t, keys, pre)
        for key, f in keys.items():
            if key in t:
                r.read(RetargetSpec, f.name, t, pre)
        values = r.read_all(RetargetSpec, t, pre)
        if values["point"] > len(points):
            raise r.fail(f"{pre}point", f"expected a landing point in 1..{len(points)}, got {values['point']}")
        to = ()
        if values["action"] == "move":
            if "to" not in t:
                raise r.fail(f"{pre}to", "is required with action = \"move\": the point's new position [x, y] in m")
            to = _xy(r, t["to"], f"{pre}to", geo)
            if math.hypot(to[0] - center[0], to[1] - center[1]) > area_radius + 1e-9:
                raise r.fail(f"{pre}to", f"point {list(to)} lies outside the landing area (radius {area_radius} m "
                             f"about {list(center)})")
        elif "to" in t:
            raise r.fail(f"{pre}to", "is used with action = \"move\" only; remove it")
        out.append(RetargetSpec(**values, to_spec=t.get("to"), to=to))
    closed: set[int] = set()
    for k in sorted(range(len(out)), key=lambda k: (out[k].at_s, k)):
        e = out[k]
        (closed.add if e.action == "close" else closed.discard)(e.point)
        if len(points) - len(closed) + len(alternates) < n:
            pre = "retarget." if single else f"retarget[{k + 1}]."
            raise r.fail(f"{pre}point", f"closing point {e.point} at {e.at_s:g} s leaves {len(points) - len(closed)} "
                         f"open landing points and {len(alternates)} alternates for {n} parafoils; add "
                         "landing.alternates or close fewer points")
    return tuple(out)


def retarget_table(retargets) -> list[dict]:
    """The events as ``[[retarget]]`` tables (:meth:`RetargetSpec.to_dict`)."""
    return [e.to_dict() for e in retargets]
