"""JSON as every command prints and writes it: numpy values as plain
numbers, and never NaN or Infinity (not JSON): a non-finite number is
written as null, the field's "no value".

>>> json_text({"energy_J": float("inf"), "q": [1.0, float("nan")]})
'{"energy_J": null, "q": [1.0, null]}'
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["json_text", "plain"]


def json_text(obj, **kw) -> str:
    """``json.dumps`` of obj with non-finite floats as null (allow_nan off)."""
    return json.dumps(plain(obj), allow_nan=False, **kw)


def plain(x: Any) -> Any:
    """x with numpy arrays and scalars turned into lists, floats and ints
    (what JSON can carry); non-finite floats become None."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    return x
