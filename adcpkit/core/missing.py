"""Missing complex velocities: missing in both parts, or not at all.

A velocity is one complex number ``U = u + i·v`` (east, north). A value with one part missing is
missing: the helpers here make it NaN in **both** parts, and the masked reductions count an
entry only where both parts are finite, so that the east and the north mean always average the
same bins. The trap they close: ``np.where(ok, U, np.nan)`` on a complex array fills with
``nan + 0j``, whose north part is a finite zero, and ``np.nanmean(U.imag)`` then divides the
accepted bins' sum by every bin (issue 18 §1).

- :data:`COMPLEX_NAN`: ``complex(nan, nan)``, the one fill value;
- :func:`complex_valid`: both parts finite;
- :func:`complex_missing`: the values kept where a mask says so and valid, ``COMPLEX_NAN`` elsewhere;
- :func:`complex_from_uv`: ``u + i·v`` from two real arrays, missing where either is;
- :func:`uv_missing`: the real pair with NaN in both where either is missing;
- :func:`complex_nanmean`: mean and count over the valid entries.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COMPLEX_NAN", "complex_valid", "complex_missing", "complex_from_uv", "uv_missing",
           "complex_nanmean"]

#: The missing complex value: NaN in both parts (never ``nan + 0j``).
COMPLEX_NAN = complex(np.nan, np.nan)


def complex_valid(z) -> np.ndarray:
    """True where both parts of `z` are finite.

    Parameters
    ----------
    z : array-like
        Complex (or real) values, m/s.

    Returns
    -------
    numpy.ndarray of bool
    """
    z = np.asarray(z)
    return np.isfinite(z.real) & np.isfinite(z.imag)


def complex_missing(z, keep=None) -> np.ndarray:
    """`z` where `keep` is True and both parts are finite, :data:`COMPLEX_NAN` elsewhere.

    Parameters
    ----------
    z : array-like
        Complex values, m/s; not modified.
    keep : array-like of bool, optional
        Entries to keep (broadcast against `z`; default: all).

    Returns
    -------
    numpy.ndarray
        A new array of the dtype of `z` (complex128 for real input).
    """
    z = np.asarray(z)
    if not np.iscomplexobj(z):
        z = z.astype(complex)
    ok = complex_valid(z)
    if keep is not None:
        ok = ok & np.asarray(keep, bool)
    return np.where(ok, z, z.dtype.type(COMPLEX_NAN))


def complex_from_uv(u, v, dtype=complex) -> np.ndarray:
    """``u + i·v``, :data:`COMPLEX_NAN` where either part is missing.

    Parameters
    ----------
    u, v : array-like
        East and north components, m/s (broadcast together).
    dtype : numpy dtype, optional
        Complex dtype of the result (default complex128).

    Returns
    -------
    numpy.ndarray
    """
    u = np.asarray(u)
    v = np.asarray(v)
    if u.dtype.kind not in "fiub" or v.dtype.kind not in "fiub":
        u, v = np.asarray(u, float), np.asarray(v, float)
    z = np.empty(np.broadcast_shapes(u.shape, v.shape), dtype)
    z.real, z.imag = u, v  # cast straight into the parts (no float64 copies)
    np.copyto(z, z.dtype.type(COMPLEX_NAN), where=~complex_valid(z))
    return z


def uv_missing(u, v) -> tuple[np.ndarray, np.ndarray]:
    """The pair `u`, `v` with NaN in both where either is missing.

    Parameters
    ----------
    u, v : array-like
        East and north components of the same shape, m/s; not modified.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        New arrays of the input dtypes (float64 for integers).
    """
    u = np.array(u, dtype=np.result_type(np.asarray(u).dtype, np.float32), copy=True)
    v = np.array(v, dtype=np.result_type(np.asarray(v).dtype, np.float32), copy=True)
    bad = ~(np.isfinite(u) & np.isfinite(v))
    u[bad] = np.nan
    v[bad] = np.nan
    return u, v


def complex_nanmean(z, axis=None, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the valid entries of `z` (both parts finite) along `axis`, and their count.

    Parameters
    ----------
    z : array-like
        Complex values, m/s.
    axis : int, optional
        Axis of the reduction (default: all).
    weights : array-like, optional
        Non-negative weights broadcast against `z` (default: 1).

    Returns
    -------
    (mean, n) : numpy.ndarray
        Complex mean (:data:`COMPLEX_NAN` where no entry is valid, or the weights sum to 0) and
        the number of valid entries (with weights: their summed weight).
    """
    z = np.asarray(z)
    ok = complex_valid(z)
    w = ok.astype(float) if weights is None else np.where(ok, np.asarray(weights, float), 0.0)
    s = np.sum(np.where(ok, z, 0) * w, axis=axis)
    n = np.sum(w, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, s / np.where(n > 0, n, 1.0), COMPLEX_NAN)
    return mean, n
