"""JSON that strict parsers accept: a non-finite float is written as ``null``.

Python's ``json`` writes ``NaN`` and ``Infinity``, which are not JSON; results files are
read by other tools (pandas, jq, JavaScript), so they go through :func:`dumps`.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def finite_or_none(value: Any) -> Any:
    """``value`` with every non-finite float, at any depth, replaced by None (NumPy
    scalars become plain numbers)."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, indent: int | None = None) -> str:
    """``json.dumps`` of :func:`finite_or_none` of ``value``, refusing NaN outright."""
    return json.dumps(finite_or_none(value), indent=indent, allow_nan=False)
