"""JSON-ready data: arrays as lists, NaN and infinities as ``null`` (no layer: used by all)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clean_json"]


def clean_json(obj):
    """``obj`` with arrays as lists and NaN / infinities as ``None`` (JSON-ready)."""
    if isinstance(obj, dict):
        return {k: clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean_json(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
