"""Reading and documenting a scenario's tables from their declared fields.

Each table of a scenario file (``[wind]``, ``[landing]``, ``[[parafoil]]``, ...) is a
frozen dataclass of :mod:`.schema` whose fields are declared with
:func:`paraswarm.fields.declare`: type (the annotation), unit, default, bounds or
choices and one-line doc. :class:`TableReader` validates a file's table against those
declarations, one field at a time, raising :class:`ScenarioError` with one line naming
the file, the field and what is expected; :func:`file_fields`, :func:`field_list` and
:func:`markdown_table` give the keys, the module docstring's field list and the tables
of docs/scenario.md.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import typing
from typing import Any

from ..fields import MISSING, absent_value, bounds_text, has_absent, meta, within

__all__ = ["ScenarioError", "TableReader", "file_fields", "file_key", "field_list", "markdown_table", "kind_text"]


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message is one line naming file and field."""


def file_key(f: dataclasses.Field) -> str:
    """The field's key in a scenario file."""
    return f.metadata.get("key") or f.name


def file_fields(cls: type) -> dict[str, dataclasses.Field]:
    """``{key: field}`` of the fields a file may give for table ``cls``, in declared order."""
    return {file_key(f): f for f in dataclasses.fields(cls) if not f.metadata.get("derived")}


def _hint(cls: type, name: str) -> Any:
    return typing.get_type_hints(cls)[name]


def _vector_length(tp) -> int | None:
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if args and Ellipsis not in args and all(a is float for a in args):
            return len(args)
    return None


def _unit_text(f: dataclasses.Field, n: int | None = None) -> str:
    """The unit as the messages write it: `` (m)``, `` ([x, y, h] in m)``."""
    unit = f.metadata.get("unit") or ""
    axes = f.metadata.get("axes") or ()
    if n is not None and axes:
        return f" ([{', '.join(axes)}]" + (f" in {unit})" if unit else ")")
    return f" ({unit})" if unit else ""


def kind_text(cls: type, f: dataclasses.Field) -> str:
    """The field's type as the documentation writes it."""
    if f.metadata.get("shape"):
        return f.metadata["shape"]
    tp = _hint(cls, f.name)
    n = _vector_length(tp)
    if n is not None:
        axes = f.metadata.get("axes")
        return f"[{', '.join(axes)}]" if axes else f"list of {n} numbers"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", int: "integer", str: "string", bool: "true or false"}.get(tp, "")


class TableReader:
    """Validates the declared fields of one scenario file's tables (:meth:`read`)."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, msg: str) -> ScenarioError:
        """The error about field ``path``."""
        return ScenarioError(f"{self.source}: field '{path}': {msg}")

    def unknown(self, table: dict, allowed, prefix: str) -> None:
        """Refuse a key of ``table`` not in ``allowed``, naming the closest allowed one."""
        allowed = sorted(allowed)
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean '{prefix}{close[0]}'?)" if close else f"; allowed: {', '.join(allowed)}"
                raise ScenarioError(f"{self.source}: unknown field '{prefix}{key}'{hint}")

    def table(self, raw: dict, key: str, cls: type) -> dict:
        """Top-level table ``[key]`` of ``raw`` (empty if absent), its keys checked against ``cls``'s."""
        t = raw.get(key, {})
        if not isinstance(t, dict):
            raise ScenarioError(f"{self.source}: field '{key}': expected a table [{key}], got {type(t).__name__}")
        self.unknown(t, file_fields(cls), f"{key}.")
        return t

    def read(self, cls: type, name: str, table: dict, prefix: str, absent: Any = MISSING) -> Any:
        """Field ``name`` of ``cls`` from ``table`` (at ``prefix``), validated against its
        declaration; ``absent`` replaces the declared value of a field left out."""
        f = {f.name: f for f in dataclasses.fields(cls)}[name]
        key = file_key(f)
        path = f"{prefix}{key}"
        tp = _hint(cls, name)
        n = _vector_length(tp)
        if key not in table:
            if absent is not MISSING:
                return absent
            if not has_absent(f):
                raise self.fail(path, f"is required ({self._what(tp, f, n)})")
            return copy.deepcopy(absent_value(f))
        v = table[key]
        if f.metadata.get("custom"):
            return v
        if n is not None:
            return self.vector(v, path, n, f)
        if dataclasses.is_dataclass(tp):
            return self.nested(tp, v, path)
        if tp is float or tp is int:
            return self.number(v, path, f, integer=tp is int)
        if tp is str:
            return self.string(v, path, f)
        raise AssertionError(f"scenario field {cls.__name__}.{name} ({tp}) is read by its own code")

    def read_all(self, cls: type, table: dict, prefix: str) -> dict:
        """Every generic field of ``cls`` from ``table``, in declared order: ``{name: value}``."""
        return {f.name: self.read(cls, f.name, table, prefix) for f in dataclasses.fields(cls)
                if not f.metadata.get("derived") and not f.metadata.get("custom")}

    @staticmethod
    def _what(tp, f, n) -> str:
        if n is not None:
            return f"a list of {n} numbers{_unit_text(f, n)}"
        if tp is int:
            return f"an integer{_unit_text(f)}"
        if tp is str:
            return "a string"
        return f"a number{_unit_text(f)}"

    def number(self, v: Any, path: str, f: dataclasses.Field, integer: bool = False) -> float:
        """A number (an integer with ``integer``), finite unless declared unbounded, within its bounds."""
        unit = _unit_text(f)
        what = "an integer" if integer else "a number"
        span = f" {bounds_text(f)}" if bounds_text(f) else ""
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise self.fail(path, f"expected {what}{span}{unit}, got {type(v).__name__} {v!r}")
        if not math.isfinite(v) and not (f.metadata.get("unbounded") and not math.isnan(v)):
            raise self.fail(path, f"expected a finite number{span}{unit}, got {v!r}")
        if not within(v, f):
            md = meta(f)
            if md["gt"] == 0 and md["le"] is None and md["lt"] is None and md["ge"] is None:
                expected = f"a positive {'integer' if integer else 'number'}"
            elif md["ge"] == 0 and md["le"] is None and md["lt"] is None and md["gt"] is None:
                expected = f"a non-negative {'integer' if integer else 'number'}"
            else:
                expected = f"{what} {bounds_text(f)}"
            raise self.fail(path, f"expected {expected}{unit}, got {v!r}")
        return int(v) if integer else float(v)

    def vector(self, v: Any, path: str, n: int, f: dataclasses.Field) -> tuple:
        """A list of ``n`` finite numbers, as a tuple of floats."""
        unit = _unit_text(f, n)
        if not isinstance(v, list) or len(v) != n:
            raise self.fail(path, f"expected a list of {n} numbers{unit}, got {v!r}")
        out = []
        for i, e in enumerate(v):
            if isinstance(e, bool) or not isinstance(e, (int, float)):
                raise self.fail(f"{path}[{i}]", f"expected a number{unit}, got {type(e).__name__} {e!r}")
            if not math.isfinite(e):
                raise self.fail(f"{path}[{i}]", f"expected a finite number{unit}, got {e!r}")
            out.append(float(e))
        return tuple(out)

    def string(self, v: Any, path: str, f: dataclasses.Field) -> str:
        """A string: one of the declared choices (the closest named), or non-empty if declared so."""
        choices = f.metadata.get("choices") or ()
        if choices:
            listed = ", ".join(choices)
            if not isinstance(v, str):
                raise self.fail(path, f"expected one of {listed}; got {v!r}")
            folded = v.lower() if f.metadata.get("ignore_case") else v
            if folded in choices:
                return folded
            close = difflib.get_close_matches(folded, list(choices), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise self.fail(path, f"expected one of {listed}; got {v!r}{hint}")
        if f.metadata.get("nonempty"):
            if not isinstance(v, str) or not v.strip():
                raise self.fail(path, f"expected a non-empty string, got {v!r}")
        elif not isinstance(v, str):
            raise self.fail(path, f"expected a string, got {v!r}")
        return v

    def nested(self, cls: type, v: Any, path: str):
        """A sub-table (``[wind.forecast_error]``) as an instance of ``cls``."""
        keys = file_fields(cls)
        if not isinstance(v, dict):
            example = ", ".join(f"{k} = {absent_value(f)!r}" for k, f in keys.items())
            raise self.fail(path, f"expected a table {{ {example} }}, got {type(v).__name__}")
        self.unknown(v, keys, f"{path}.")
        return cls(**self.read_all(cls, v, f"{path}."))


# ------------------------------------------------------------------ documentation
def _default_text(f: dataclasses.Field, markdown: bool) -> str:
    md = meta(f)
    if md.get("default_doc"):
        return md["default_doc"]
    if not has_absent(f):
        return "required"
    v = absent_value(f)
    if dataclasses.is_dataclass(v) or v == () or v is None:
        return ""
    text = f'"{v}"' if isinstance(v, str) else (str(list(v)) if isinstance(v, tuple) else repr(v))
    return f"`{text}`" if markdown else text


def _constraint_text(f: dataclasses.Field) -> str:
    choices = f.metadata.get("choices") or ()
    if choices:
        return "one of " + ", ".join(f"`{c}`" for c in choices)
    return bounds_text(f)


def _selected(cls: type, keys) -> dict[str, dataclasses.Field]:
    fields = file_fields(cls)
    return fields if keys is None else {k: fields[k] for k in keys}


def markdown_table(cls: type, keys: "tuple | None" = None) -> str:
    """The Markdown table of the fields a file may give for table ``cls`` (those of
    ``keys`` only, if given): field, type, unit, default, meaning (the one-line doc and
    the declared bounds or choices)."""
    rows = ["| field | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for key, f in _selected(cls, keys).items():
        doc = f.metadata.get("doc", "")
        extra = _constraint_text(f)
        meaning = doc + (f"; {extra}" if extra else "")
        rows.append(f"| `{key}` | {kind_text(cls, f)} | {f.metadata.get('unit') or ''} | "
                    f"{_default_text(f, True)} | {meaning.replace('|', chr(92) + '|')} |")
    return "\n".join(rows)


def field_list(tables: dict) -> str:
    """The fields of ``tables`` (``{heading: class}`` or ``{heading: (class, keys)}``) as
    reStructuredText lines for a module docstring: each field with its unit, default,
    doc and bounds or choices."""
    lines = []
    for heading, cls in tables.items():
        cls, keys = cls if isinstance(cls, tuple) else (cls, None)
        lines.append(heading)
        for key, f in _selected(cls, keys).items():
            unit = f.metadata.get("unit") or ""
            default = _default_text(f, False)
            extra = _constraint_text(f).replace("`", "")
            bits = [b for b in (f"[{unit}]" if unit else "", f"default {default}" if default else "") if b]
            head = f"    ``{key}``" + (f" ({', '.join(bits)})" if bits else "")
            lines.append(f"{head}: {f.metadata.get('doc', '')}" + (f"; {extra}" if extra else ""))
    return "\n".join(lines)
