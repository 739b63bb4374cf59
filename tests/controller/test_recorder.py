"""Recorder: columns, growth, export."""

import numpy as np
import pytest

from station.recorder import Recorder


def test_columns_grow_and_export():
    rec = Recorder({"t": (), "q": (3,), "n": ((), np.int64)})
    for k in range(10):
        rec.append(t=k * 0.01, q=[k, 2 * k, 3 * k], n=k)
    a = rec.arrays()
    assert len(rec) == 10
    assert a["q"].shape == (10, 3) and a["n"].dtype == np.int64
    np.testing.assert_allclose(a["q"][:, 2], 3 * np.arange(10))


def test_missing_or_unknown_column_refused():
    rec = Recorder({"t": ()})
    with pytest.raises(KeyError, match="missing"):
        rec.append()
    with pytest.raises(KeyError, match="unknown"):
        rec.append(t=0.0, x=1)
    assert len(rec) == 0
