"""Timed records in named channels: what an agent measures over a flight.

A :class:`Recorder` holds channels (``"nmpc"``, ``"guidance"``, ...), each a table of
records with a time ``t`` and a fixed set of named fields, as do-mpc's ``Data`` does::

    rec = Recorder({"nmpc": ("solve_time_s", "success")})
    rec.log("nmpc", 3.0, solve_time_s=0.012, success=True)
    rec["nmpc"]["solve_time_s"]          # array([0.012])
    rec.rows("nmpc", "t", "success")     # [(3.0, True)]

The recorder is plain data (dicts of lists of the logged values, unchanged): it pickles,
so it crosses process boundaries with the agent's report
(:mod:`~paraswarm.coordination.transport`), and :meth:`Recorder.to_dict` /
:meth:`Recorder.from_dict` round-trip it.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["Recorder"]


def _column_array(values: list) -> np.ndarray:
    """``values`` as an array: numeric or boolean values as numbers, strings as strings,
    anything else (trajectories, arrays of differing shapes) as a 1-D object array."""
    if all(isinstance(v, (bool, int, float, np.number, np.bool_)) for v in values):
        return np.asarray(values) if values else np.zeros(0)
    if all(isinstance(v, str) for v in values):
        return np.asarray(values, dtype=str)
    out = np.empty(len(values), dtype=object)
    for k, v in enumerate(values):  # element-wise: sequences stay elements
        out[k] = v
    return out


class Recorder:
    """Records in named channels, each with a time ``t`` and fixed fields.

    Parameters
    ----------
    channels : mapping of str to sequence of str, optional
        Channels declared up front (``{name: fields}``, ``t`` implied): they exist,
        empty, before their first record. A channel not declared is declared by its
        first :meth:`log` with that record's fields.

    Notes
    -----
    The values are stored as logged, one list per field; :meth:`column` and
    :meth:`rows` return them unchanged (new lists), ``recorder[channel]`` as arrays.
    """

    def __init__(self, channels: Mapping[str, Sequence[str]] | None = None):
        self._fields: dict[str, tuple[str, ...]] = {}
        self._data: dict[str, dict[str, list]] = {}
        for name, fields in (channels or {}).items():
            self.declare(name, *fields)

    # ------------------------------------------------------------------ writing
    def declare(self, channel: str, *fields: str) -> None:
        """Declare ``channel`` with ``fields`` (besides ``t``).

        Raises
        ------
        ValueError
            A field named ``t`` or given twice, or the channel already declared with
            other fields.
        """
        if "t" in fields or len(set(fields)) != len(fields):
            raise ValueError(f"Recorder: channel {channel!r}: fields must be distinct and not 't', got {fields}")
        full = ("t", *fields)
        if channel in self._fields:
            if self._fields[channel] != full:
                raise ValueError(f"Recorder: channel {channel!r} has fields {self._fields[channel][1:]}, "
                                 f"not {fields}")
            return
        self._fields[channel] = full
        self._data[channel] = {f: [] for f in full}

    def log(self, channel: str, t: float, **values: Any) -> None:
        """Append one record at time ``t`` (s) to ``channel``.

        Raises
        ------
        ValueError
            ``values`` do not name exactly the channel's fields.
        """
        if channel not in self._fields:
            self.declare(channel, *values)
        fields = self._fields[channel]
        if set(values) != set(fields[1:]):
            raise ValueError(f"Recorder: channel {channel!r} records {fields[1:]}, got {tuple(values)}")
        cols = self._data[channel]
        cols["t"].append(float(t))
        for name in fields[1:]:
            cols[name].append(values[name])

    def amend(self, channel: str, **values: Any) -> None:
        """Replace fields of the last record of ``channel`` (a verdict learnt after the
        record was made).

        Raises
        ------
        ValueError
            ``channel`` has no record, or ``values`` name a field it does not have.
        """
        cols = self._data.get(channel)
        if not cols or not cols["t"]:
            raise ValueError(f"Recorder: channel {channel!r} has no record to amend")
        unknown = set(values) - set(self._fields[channel][1:])
        if unknown:
            raise ValueError(f"Recorder: channel {channel!r} has no fields {sorted(unknown)}")
        for name, value in values.items():
            cols[name][-1] = value

    # ------------------------------------------------------------------ reading
    @property
    def channels(self) -> tuple[str, ...]:
        """The declared channels, in declaration order."""
        return tuple(self._fields)

    def fields(self, channel: str) -> tuple[str, ...]:
        """The fields of ``channel``, ``t`` first."""
        return self._fields[self._known(channel)]

    def size(self, channel: str) -> int:
        """The number of records in ``channel``."""
        return len(self._data[self._known(channel)]["t"])

    def column(self, channel: str, name: str) -> list:
        """The values of field ``name`` of ``channel`` as logged, in order (a new list)."""
        cols = self._data[self._known(channel)]
        if name not in cols:
            raise KeyError(f"Recorder: channel {channel!r} has no field {name!r}; fields: "
                           f"{', '.join(self._fields[channel])}")
        return list(cols[name])

    def rows(self, channel: str, *names: str) -> list[tuple]:
        """The records of ``channel`` as tuples of the fields ``names`` (default all,
        ``t`` first), in order."""
        names = names or self.fields(channel)
        return list(zip(*(self.column(channel, n) for n in names)))

    def __getitem__(self, channel: str) -> dict[str, np.ndarray]:
        """The columns of ``channel`` as arrays, ``{field: array}`` (``t`` first)."""
        return {name: _column_array(col) for name, col in self._data[self._known(channel)].items()}

    def __contains__(self, channel: object) -> bool:
        return channel in self._fields

    def _known(self, channel: str) -> str:
        if channel not in self._fields:
            raise KeyError(f"Recorder: no channel {channel!r}; channels: {', '.join(self._fields) or 'none'}")
        return channel

    # ------------------------------------------------------------------ plain data
    def to_dict(self) -> dict[str, dict[str, list]]:
        """``{channel: {field: values}}``, ``t`` first (new lists of the logged values)."""
        return {ch: {f: list(v) for f, v in cols.items()} for ch, cols in self._data.items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Mapping[str, Sequence]]) -> "Recorder":
        """The recorder :meth:`to_dict` describes.

        Raises
        ------
        ValueError
            A channel without ``t`` first or with columns of different lengths.
        """
        rec = cls()
        for ch, cols in data.items():
            names = list(cols)
            if not names or names[0] != "t":
                raise ValueError(f"Recorder.from_dict: channel {ch!r} must list 't' first, got {names}")
            if len({len(v) for v in cols.values()}) > 1:
                raise ValueError(f"Recorder.from_dict: channel {ch!r} has columns of different lengths")
            rec.declare(ch, *names[1:])
            rec._data[ch] = {f: list(v) for f, v in cols.items()}
        return rec

    def __repr__(self) -> str:
        sizes = ", ".join(f"{ch}: {len(cols['t'])}" for ch, cols in self._data.items())
        return f"Recorder({sizes})"
