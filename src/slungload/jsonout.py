"""Strict JSON output: no NaN or Infinity, ever (they are not JSON)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_safe", "json_text"]


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python values and non-finite floats as
    None ("no value"); mappings get string keys."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_text(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`json_safe` (``value``) with ``allow_nan=False``."""
    return json.dumps(json_safe(value), allow_nan=False, **kwargs)
