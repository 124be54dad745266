"""JSON as every fracsync file writes it: strict (no bare ``NaN``), numpy converted.

Non-finite floats become ``null`` (strict parsers reject ``NaN`` and ``Infinity``), numpy
scalars and arrays become Python numbers and lists, tuples become lists, anything else its
``repr``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable"]


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON types (see the module docstring)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return repr(obj)


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps(jsonable(obj))``, strict (``allow_nan=False``)."""
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
