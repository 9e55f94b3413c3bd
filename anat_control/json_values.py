"""Infinity in JSON, both ways, in one place: JSON has neither inf nor NaN.

Written (:func:`to_json`, :func:`finite_or_none`): a non-finite float becomes ``null``, numpy
values plain Python ones, tuples lists, paths strings. Read back (:func:`inf_from_none`):
``null`` where a number is expected is inf. The package writes inf for what has no bound (no
effort limit) and for what a diverged run measured (its metrics), so that reading ``null``
as inf gives back what was written; NaN is written as ``null`` as well and read back as inf
(a metric that could not be computed counts as a failure).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def finite_or_none(value) -> float | None:
    """``float(value)``, or None when it is not finite."""
    value = float(value)
    return value if math.isfinite(value) else None


def to_json(value):
    """``value`` with plain JSON types, recursively: non-finite floats None, numpy scalars and
    arrays Python numbers and lists, tuples lists, mapping keys strings, paths strings."""
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_json(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return finite_or_none(value)
    if isinstance(value, Path):
        return str(value)
    return value


def inf_from_none(value):
    """``value`` read from JSON with None as inf, recursively through lists (and tuples,
    which come back as lists)."""
    if value is None:
        return math.inf
    if isinstance(value, (list, tuple)):
        return [inf_from_none(v) for v in value]
    return value
