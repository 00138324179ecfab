"""Declared fields: each field of a frozen dataclass declared once, with its default,
one-line doc, unit, allowed choices and bounds as the field's metadata.

The settings tree (:mod:`paraswarm.settings`) and the scenario schema
(:mod:`paraswarm.scenario.schema`) declare their fields with :func:`declare`; their
validators at the boundary, their generated documentation (numpydoc ``Attributes``,
``paraswarm settings``, docs/scenario.md, the command line's short options) and the
test suite read the declarations. This module imports nothing of the package.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

__all__ = ["MISSING", "declare", "meta", "field_doc", "document", "bounds_text", "within", "absent_value",
           "has_absent"]

#: Marks a declaration without a default (the field is required).
MISSING = dataclasses.MISSING


def declare(default: Any = MISSING, doc: str = "", unit: "str | None" = None, *, choices: tuple = (),
            factory: Any = MISSING, derived: str = "", unbounded: bool = False, ge: "float | None" = None,
            gt: "float | None" = None, le: "float | None" = None, lt: "float | None" = None,
            absent: Any = MISSING, default_doc: str = "", key: str = "", axes: tuple = (),
            ignore_case: bool = False, nonempty: bool = False, custom: bool = False, shape: str = "") -> Any:
    """A dataclass field with its declaration as metadata.

    Parameters
    ----------
    default, factory
        The dataclass default (or its factory); also the value a file that leaves the
        field out gives it, unless ``absent`` says otherwise.
    doc : str
        One-line doc: what the field is.
    unit : str or None
        Its unit (``""``: unitless by declaration; ``None``: not declared).
    choices : tuple
        The allowed values, if a closed set.
    derived : str
        The field is not read from outside; the string names where its value comes from.
    unbounded : bool
        A number that may be infinite; other numbers must be finite.
    ge, gt, le, lt : float, optional
        Bounds: value >= ge, > gt, <= le, < lt.
    absent
        The value of a field left out of a file where it differs from the dataclass
        default (a required dataclass field with a file default).
    default_doc : str
        How the documentation states the default, where it is not a constant (e.g.
        ``"into the wind"``, ``"one per parafoil"``).
    key : str
        The field's key in a file where it differs from the attribute's name.
    axes : tuple of str
        A vector's component names, in order (``("x", "y", "h")``).
    ignore_case : bool
        Choices are matched without regard to case (and stored in the declared case).
    nonempty : bool
        A string that must hold more than white space.
    custom : bool
        Read by its owner's own code (a shape the generic reader does not know), still
        declared for the documentation and the list of allowed keys.
    shape : str
        How the documentation states the type of a ``custom`` field.
    """
    md = {"doc": doc, "unit": unit, "choices": tuple(choices), "derived": derived, "unbounded": unbounded,
          "ge": ge, "gt": gt, "le": le, "lt": lt, "absent": absent, "default_doc": default_doc, "key": key,
          "axes": tuple(axes), "ignore_case": ignore_case, "nonempty": nonempty, "custom": custom, "shape": shape}
    if factory is not MISSING:
        return dataclasses.field(default_factory=factory, metadata=md)
    return dataclasses.field(default=default, metadata=md)


def meta(f: dataclasses.Field) -> dict:
    """A field's declaration (empty values for an undeclared field)."""
    md = dict(f.metadata)
    md.setdefault("doc", "")
    md.setdefault("unit", None)
    md.setdefault("choices", ())
    for name in ("ge", "gt", "le", "lt"):
        md.setdefault(name, None)
    md.setdefault("absent", MISSING)
    return md


def field_doc(cls: type, name: str) -> str:
    """The one-line doc of field ``name`` of dataclass ``cls``, with its unit."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    unit = f.metadata.get("unit") or ""
    return f.metadata.get("doc", "") + (f" [{unit}]" if unit else "")


def document(cls):
    """Append a numpydoc ``Attributes`` section built from the fields' declarations."""
    lines = ["", "    Attributes", "    ----------"]
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = getattr(hints[f.name], "__name__", None) or str(hints[f.name]).replace("typing.", "")
        lines.append(f"    {f.name} : {tp}")
        lines.append(f"        {field_doc(cls, f.name)}")
    cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n" + "\n".join(lines) + "\n"
    return cls


def _num(x: float) -> str:
    return f"{x:g}"


def bounds_text(f: dataclasses.Field) -> str:
    """The declared bounds as text: ``">= 0"``, ``"> 0"``, ``"in [0, 1)"``, ``"in (0, 1]"``;
    empty without bounds."""
    md = meta(f)
    lo, lo_open = (md["gt"], True) if md["gt"] is not None else (md["ge"], False)
    hi, hi_open = (md["lt"], True) if md["lt"] is not None else (md["le"], False)
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_num(hi)}"
    return ""


def within(value: float, f: dataclasses.Field) -> bool:
    """Whether ``value`` satisfies the field's declared bounds (NaN never does)."""
    md = meta(f)
    if math.isnan(value):
        return False
    return ((md["ge"] is None or value >= md["ge"]) and (md["gt"] is None or value > md["gt"])
            and (md["le"] is None or value <= md["le"]) and (md["lt"] is None or value < md["lt"]))


def has_absent(f: dataclasses.Field) -> bool:
    """Whether a file may leave the field out (it has a default or an ``absent`` value)."""
    return (meta(f)["absent"] is not MISSING or f.default is not MISSING
            or f.default_factory is not MISSING)


def absent_value(f: dataclasses.Field) -> Any:
    """The value of the field left out of a file (:func:`has_absent` must hold)."""
    md = meta(f)
    if md["absent"] is not MISSING:
        return md["absent"]
    if f.default is not MISSING:
        return f.default
    return f.default_factory()
