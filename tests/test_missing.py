"""adcpkit.core.missing: complex velocities missing in both parts (issue 18 §1)."""

from __future__ import annotations

import numpy as np

from adcpkit.core.missing import (
    COMPLEX_NAN,
    complex_from_uv,
    complex_missing,
    complex_nanmean,
    complex_valid,
    uv_missing,
)


def test_the_trap_it_closes():
    """np.where(mask, U, np.nan) on complex64 fills with nan + 0j: a finite north part of 0,
    which np.nanmean of the north parts counts. complex_missing fills with NaN in both parts."""
    U = np.array([1 + 2j, 3 + 4j, 5 + 6j], np.complex64)
    keep = np.array([True, False, True])
    trap = np.where(keep, U, np.nan)
    assert np.isnan(trap.real[1]) and trap.imag[1] == 0.0
    assert np.nanmean(trap.imag) == np.float32(8 / 3)  # divides the kept north parts by 3
    good = complex_missing(U, keep)
    assert good.dtype == np.complex64 and np.isnan(good.real[1]) and np.isnan(good.imag[1])
    assert np.nanmean(good.imag) == 4.0
    mean, n = complex_nanmean(good)
    assert mean == 3 + 4j and n == 2


def test_half_missing_is_missing():
    """A value with one part missing is missing in both, in every helper."""
    u = np.array([1.0, np.nan, 3.0, 4.0])
    v = np.array([1.0, 2.0, np.nan, 4.0])
    z = complex_from_uv(u, v)
    np.testing.assert_array_equal(complex_valid(z), [True, False, False, True])
    assert np.isnan(z.real[1:3]).all() and np.isnan(z.imag[1:3]).all()
    uu, vv = uv_missing(u, v)
    np.testing.assert_array_equal(np.isnan(uu), np.isnan(vv))
    assert np.isnan(u[1]) and not np.isnan(v[1])  # inputs untouched
    m, n = complex_nanmean(u + 1j * v)
    assert m == 2.5 + 2.5j and n == 2
    mw, w = complex_nanmean(np.array([1 + 1j, 3 + 3j, np.nan + 0j]), weights=[1.0, 3.0, 10.0])
    assert mw == 2.5 + 2.5j and w == 4.0


def test_means_along_an_axis_and_empty_rows():
    z = np.array([[1 + 1j, COMPLEX_NAN], [COMPLEX_NAN, COMPLEX_NAN]])
    m, n = complex_nanmean(z, axis=1)
    assert m[0] == 1 + 1j and np.isnan(m[1].real) and np.isnan(m[1].imag)
    np.testing.assert_array_equal(n, [1, 0])
