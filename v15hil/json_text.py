"""JSON as every command prints and writes it: numpy values as plain
numbers, and never NaN or Infinity (not JSON): a non-finite number is
written as null, the field's "no value".

>>> json_text({"energy_J": float("inf"), "q": [1.0, float("nan")]})
'{"energy_J": null, "q": [1.0, null]}'
"""

from __future__ import annotations

import json

__all__ = ["json_text"]


def json_text(obj, **kw) -> str:
    """``json.dumps`` of obj with non-finite floats as null (allow_nan off)."""
    from controller.runtime.zenoh_layout import plain

    return json.dumps(plain(obj), allow_nan=False, **kw)
