"""Injected faults of a scenario: ``[[fault]]`` tables (beyond the paper).

The taxonomy follows PX4's failure injection (off, stuck, wrong, slow, delayed,
intermittent) for a swarm of parafoils::

    [[fault]]
    kind = "controls-stuck"   # see FAULT_KINDS
    parafoil = 3              # 1-based id; omit for every parafoil (link faults only)
    t_start_s = 40.0
    duration_s = inf          # optional, default inf
    delta_l = 0.8             # per kind, see FAULT_PARAMETERS
    delta_r = 0.1

Kinds and what they do:

``agent-off``
    The parafoil's computer dies: its agent answers nothing from ``t_start_s``; the
    vehicle holds the last command it received.
``controls-stuck``
    The brake lines stick: the vehicle flies ``(delta_l, delta_r)`` whatever it is
    commanded.
``canopy``
    A partly open canopy: the vehicle sinks ``sink_factor`` times faster in the trim glide
    (a smaller canopy area) and does not steer (no moment from asymmetric deflection).
``link-delay``
    The agent's replies reach the coordinator ``delay_s`` late.
``link-drop``
    Each reply of the agent is lost with ``drop_probability`` (seeded by the run).
``garbage``
    The agent's replies are corrupt (non-finite values).
``solver-slow``
    Each solve of the agent takes ``extra_s`` longer on the loop's clock.

:func:`parse_faults` validates the tables at the boundary (one line naming the field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "FAULT_PARAMETERS", "VEHICLE_FAULTS", "LINK_FAULTS", "FaultSpec", "FaultError",
           "parse_faults", "fault_table"]

#: Every fault kind.
FAULT_KINDS = ("agent-off", "controls-stuck", "canopy", "link-delay", "link-drop", "garbage", "solver-slow")
#: Kinds that leave the vehicle unhealthy (it no longer flies its guidance).
VEHICLE_FAULTS = ("agent-off", "controls-stuck", "canopy")
#: Kinds that may be given for every parafoil at once (``parafoil`` omitted).
LINK_FAULTS = ("link-delay", "link-drop", "garbage")
#: Per kind, its parameters: ``name -> (default or None if required, lower, upper, unit)``;
#: bounds are inclusive.
FAULT_PARAMETERS: dict[str, dict[str, tuple]] = {
    "agent-off": {},
    "controls-stuck": {"delta_l": (None, 0.0, 1.0, ""), "delta_r": (None, 0.0, 1.0, "")},
    "canopy": {"sink_factor": (1.3, 1.0, 3.0, "")},
    "link-delay": {"delay_s": (None, 0.0, math.inf, " s")},
    "link-drop": {"drop_probability": (None, 0.0, 1.0, "")},
    "garbage": {},
    "solver-slow": {"extra_s": (None, 0.0, math.inf, " s")},
}
_COMMON = ("kind", "parafoil", "t_start_s", "duration_s")


class FaultError(ValueError):
    """A fault table that cannot be used; the message names the field and the fix."""


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault (plain, validated values).

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    agent : int or None
        The 0-based parafoil, or ``None`` for every parafoil (link faults).
    t_start_s, duration_s : float
        When it starts and how long it lasts, s (``inf``: to the end).
    params : tuple of (str, float)
        The kind's parameters (:data:`FAULT_PARAMETERS`), defaults filled in.
    """

    kind: str
    agent: int | None
    t_start_s: float
    duration_s: float = math.inf
    params: tuple = ()

    def param(self, name: str) -> float:
        """The kind's parameter ``name`` (:data:`FAULT_PARAMETERS`)."""
        for key, value in self.params:
            if key == name:
                return value
        raise KeyError(f"a {self.kind} fault has no parameter {name!r}")

    @property
    def t_end_s(self) -> float:
        """When it ends, s."""
        return self.t_start_s + self.duration_s

    def active(self, t: float) -> bool:
        """In force at time ``t`` (s): ``t_start_s <= t < t_end_s``."""
        return self.t_start_s <= t < self.t_end_s

    def hits(self, agent: int) -> bool:
        """Whether it concerns the 0-based ``agent``."""
        return self.agent is None or self.agent == agent

    @property
    def unhealthy(self) -> bool:
        """A vehicle fault (:data:`VEHICLE_FAULTS`)."""
        return self.kind in VEHICLE_FAULTS

    def to_dict(self) -> dict:
        """The fault as its table (1-based ``parafoil``, omitted for every parafoil)."""
        out = {"kind": self.kind, "t_start_s": self.t_start_s, "duration_s": self.duration_s}
        if self.agent is not None:
            out["parafoil"] = self.agent + 1
        out.update(dict(self.params))
        return out


def _a(kind: str) -> str:
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def _number(value, path: str, lo: float, hi: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FaultError(f"field '{path}': expected a number{unit}, got {type(value).__name__} {value!r}")
    v = float(value)
    if math.isnan(v) or not lo <= v <= hi:
        span = f"in [{lo:g}, {hi:g}]{unit}" if math.isfinite(hi) else f">= {lo:g}{unit}"
        raise FaultError(f"field '{path}': expected a number {span}, got {value!r}")
    return v


def parse_faults(tables, n: int, prefix: str = "fault") -> tuple[FaultSpec, ...]:
    """Validate ``[[fault]]`` tables for a scenario of ``n`` parafoils.

    Raises
    ------
    FaultError
        The first problem, naming ``prefix[k].field`` and what is expected.
    """
    import difflib

    if tables is None:
        return ()
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise FaultError(f"field '{prefix}': expected [[{prefix}]] tables (a list of tables)")
    out = []
    for k, t in enumerate(tables):
        pre = f"{prefix}[{k + 1}]"
        kind = t.get("kind")
        if kind not in FAULT_KINDS:
            close = difflib.get_close_matches(str(kind), FAULT_KINDS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise FaultError(f"field '{pre}.kind': expected one of {', '.join(FAULT_KINDS)}; got {kind!r}{hint}")
        spec = FAULT_PARAMETERS[kind]
        for key in t:
            if key not in _COMMON and key not in spec:
                allowed = ", ".join(_COMMON + tuple(spec))
                raise FaultError(f"field '{pre}.{key}': not a field of {_a(kind)} fault; allowed: {allowed}")
        if "parafoil" in t:
            p = t["parafoil"]
            if isinstance(p, bool) or not isinstance(p, int) or not 1 <= p <= n:
                raise FaultError(f"field '{pre}.parafoil': expected a parafoil id in 1..{n}, got {p!r}")
            agent = p - 1
        elif kind in LINK_FAULTS:
            agent = None
        else:
            raise FaultError(f"field '{pre}.parafoil': {_a(kind)} fault needs the parafoil it hits (1..{n})")
        if "t_start_s" not in t:
            raise FaultError(f"field '{pre}.t_start_s': is required (when the fault starts, s >= 0)")
        t0 = _number(t["t_start_s"], f"{pre}.t_start_s", 0.0, math.inf, " s")
        if math.isinf(t0):
            raise FaultError(f"field '{pre}.t_start_s': expected a finite time, got {t['t_start_s']!r}")
        dur = _number(t.get("duration_s", math.inf), f"{pre}.duration_s", 0.0, math.inf, " s")
        if not dur > 0:
            raise FaultError(f"field '{pre}.duration_s': expected a positive duration (s; inf: to the end), got "
                             f"{t['duration_s']!r}")
        params = []
        for name, (default, lo, hi, unit) in spec.items():
            if name not in t:
                if default is None:
                    span = f"in [{lo:g}, {hi:g}]{unit}" if math.isfinite(hi) else f">= {lo:g}{unit}"
                    raise FaultError(f"field '{pre}.{name}': is required for {_a(kind)} fault (a number {span})")
                params.append((name, float(default)))
            else:
                params.append((name, _number(t[name], f"{pre}.{name}", lo, hi, unit)))
        out.append(FaultSpec(kind=kind, agent=agent, t_start_s=t0, duration_s=dur, params=tuple(params)))
    return tuple(out)


def fault_table(faults) -> list[dict]:
    """The faults as ``[[fault]]`` tables (:meth:`FaultSpec.to_dict`)."""
    return [f.to_dict() for f in faults]
