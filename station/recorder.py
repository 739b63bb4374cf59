"""In-memory columnar recorder of time-stamped controller data (the upload
area of CPU_1, in memory); export to numpy arrays. A later issue adds an
on-disk format.

Columns are declared up front with their per-sample shape and dtype. A
sample appends one value per column to a Python list (cheap inside the
control loop); :meth:`Recorder.arrays` turns each column into one array.

>>> rec = Recorder({"t": (), "q": (3,)})
>>> rec.append(t=0.0, q=[1.0, 2.0, 3.0])
>>> rec.append(t=0.01, q=[1.5, 2.0, 3.0])
>>> rec.arrays()["q"][:, 0].tolist()
[1.0, 1.5]
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

__all__ = ["Recorder"]


class Recorder:
    """Columns name -> shape or (shape, dtype); dtype defaults to float64."""

    def __init__(self, columns: Mapping[str, tuple]) -> None:
        self._spec = {}
        for name, spec in columns.items():
            if isinstance(spec, tuple) and len(spec) == 2 and not isinstance(spec[1], int):
                shape, dtype = spec
            else:
                shape, dtype = spec, np.float64
            self._spec[name] = (tuple(shape), np.dtype(dtype))
        self._cols: dict[str, list] = {n: [] for n in self._spec}
        self._keys = self._cols.keys()
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def columns(self) -> list[str]:
        return list(self._spec)

    def append(self, **values) -> None:
        """One sample: a value for every column (missing or extra names refused).
        Array values are kept by reference: pass arrays not modified later."""
        if values.keys() != self._keys:
            missing = set(self._keys) - set(values)
            extra = set(values) - set(self._keys)
            raise KeyError(f"recorder sample: missing {sorted(missing)}, unknown {sorted(extra)}")
        for name, col in self._cols.items():
            col.append(values[name])
        self._n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded columns as arrays of shape (n, *shape)."""
        out = {}
        for name, (shape, dtype) in self._spec.items():
            col = self._cols[name]
            a = np.array(col, dtype=dtype) if col else np.zeros((0,) + shape, dtype)
            if a.shape[1:] != shape:
                raise ValueError(f"recorder column {name}: samples of shape {a.shape[1:]}, "
                                 f"declared {shape}")
            out[name] = a
        return out
