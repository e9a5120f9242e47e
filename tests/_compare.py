"""Comparing two Datasets variable by variable, for the tests that hold two paths to the same
output (serial and parallel, rbin and text logs, one chunk and several)."""

from __future__ import annotations

import numpy as np


def assert_variables_close(a, b, *, atol: float) -> None:
    """Every variable of `a` equals `b`'s: floating and complex values within `atol` (no
    relative tolerance, NaN where NaN), all others exactly."""
    for name in a.variables:
        x, y = a[name].values, b[name].values
        if x.dtype.kind in "fc":
            np.testing.assert_allclose(y, x, rtol=0, atol=atol, equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)
