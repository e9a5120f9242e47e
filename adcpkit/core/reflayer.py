"""Reference layer: ship velocity relative to the water per ensemble (CODAS ``adcpsect`` nav).

Stage 2 of the calibration chain (method notes §2.3). ``S_k`` is the mean over the reference
layer (default bins 5–20, 1-based) of the measured water velocity relative to the ship, bins
with percent good below ``pg_min`` excluded; the ship velocity relative to the water is
``U_R = −S`` (what the CODAS ``.nav`` file holds). With the ship velocity over ground ``V`` from
the fixes, the absolute reference-layer velocity is ``Q = V + S`` (CODAS ``refabs``).
"""

from __future__ import annotations

import warnings

import numpy as np
import xarray as xr

from adcpkit.core.missing import COMPLEX_NAN, complex_from_uv, complex_missing, complex_nanmean, complex_valid
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError

__all__ = ["reference_layer", "nominal_depth", "layer_mask"]


def nominal_depth(cruise: xr.Dataset) -> np.ndarray:
    """Depth of each bin centre, m: ``depth`` itself on a fixed grid; with per-ensemble cells
    (``depth`` on (time, depth_cell), docs/data-model.md) the median over the ensembles that have
    the bin (NaN for a bin no ensemble has).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset.

    Returns
    -------
    numpy.ndarray
        (depth_cell,) metres, positive down.
    """
    depth = cruise["depth"].values.astype(float)
    if depth.ndim == 1:
        return depth
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(depth, axis=0)


def layer_mask(cruise: xr.Dataset, bins: tuple[int, int] | None = None,
               depth_range: tuple[float, float] | None = None) -> tuple[np.ndarray, float, float]:
    """Which bins of each ensemble form a layer: bins `bins` (1-based, inclusive) on a fixed
    grid, or the cells whose centres lie within `depth_range` (m) in each ensemble.

    With per-ensemble cells and only `bins` given, the layer is the depth range between the
    :func:`nominal_depth` of its first and last bin, so that it keeps its depth when the cells
    change size or count.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset.
    bins : (int, int), optional
        First and last bin, 1-based, inclusive.
    depth_range : (float, float), optional
        Top and bottom of the layer, m (positive down); overrides `bins`.

    Returns
    -------
    (mask, top, bottom)
        (time, depth_cell) bool and the layer's top and bottom, m (bin-centre depths).
    """
    depth = cruise["depth"].values.astype(float)
    n_time, n_cells = cruise.sizes["time"], cruise.sizes["depth_cell"]
    if depth_range is None and depth.ndim == 1:
        first, last = bins
        mask = np.zeros((n_time, n_cells), bool)
        mask[:, first - 1:last] = True
        return mask, float(depth[first - 1]), float(depth[last - 1])
    if depth_range is None:
        nominal = nominal_depth(cruise)
        top, bottom = float(nominal[bins[0] - 1]), float(nominal[bins[1] - 1])
    else:
        top, bottom = (float(x) for x in depth_range)
    if not (np.isfinite(top) and np.isfinite(bottom) and top <= bottom):
        raise ValueError(f"the layer's depth range ({top}, {bottom}) m is not a range; give "
                         "(top, bottom), metres positive down, top <= bottom")
    d2 = np.broadcast_to(depth, (n_time, n_cells))
    with np.errstate(invalid="ignore"):
        mask = (d2 >= top - 1e-6) & (d2 <= bottom + 1e-6)
    return mask, top, bottom


def reference_layer(cruise: xr.Dataset, *, bins: tuple[int, int] = (5, 20), pg_min: float = 30.0,
                    min_bins: int = 3, depth_range: tuple[float, float] | None = None) -> xr.Dataset:
    """Ship velocity relative to the water per ensemble, from a reference layer of bins.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md); ``u``, ``v`` as recorded or already rotated.
    bins : (int, int), keyword-only
        First and last bin of the layer, 1-based, inclusive (default 5–20 as [P10]). With
        per-ensemble cells (``depth`` on (time, depth_cell)) the layer is the depth range of
        these bins in the cruise's :func:`nominal_depth` (:func:`layer_mask`).
    pg_min : float, keyword-only
        Bins with percent good below this are excluded, percent (default 30; ignored when the
        cruise has no ``pg``).
    min_bins : int, keyword-only
        Fewer valid bins than this gives NaN for the ensemble (default 3).
    depth_range : (float, float), optional, keyword-only
        The layer as the cells whose centres lie within (top, bottom), m positive down, in
        each ensemble; overrides `bins`.

    Returns
    -------
    xarray.Dataset
        On ``time``: ``u_ship_water``, ``v_ship_water`` (m/s, ship velocity relative to the
        reference layer, ``U_R = −S``), ``ref_n_bins`` (valid bins), ``ref_var``
        ((m/s)², mean squared deviation of the bins from the layer mean, u and v summed) and
        the layer's ``depth_top``/``depth_bottom`` in attrs with the parameters. A bin is valid
        when both u and v are (:mod:`adcpkit.core.missing`).
    """
    first, last = bins
    n_cells = cruise.sizes["depth_cell"]
    if depth_range is None and not (1 <= first <= last <= n_cells):
        if 1 <= first <= last:  # a legal layer the profile is too short for (e.g. 5-20 in 16 bins)
            raise InsufficientDataError(
                f"reference bins {tuple(bins)} do not fit the {n_cells} bins of the cruise; give "
                f"a reference layer inside 1-{n_cells} (reference_bins, 1-based, first <= last)")
        raise ValueError(f"reference bins {bins} do not fit the {n_cells} bins of the cruise; "
                         "give (first, last), 1-based, first <= last")
    in_layer, top, bottom = layer_mask(cruise, bins, depth_range)
    U = complex_from_uv(cruise["u"].values, cruise["v"].values)
    good = in_layer & complex_valid(U)
    if "pg" in cruise:
        good &= cruise["pg"].values >= pg_min
    S, n = complex_nanmean(complex_missing(U, good), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(good, np.abs(U - S[:, None]) ** 2, 0.0).sum(axis=1) / n
    n = n.astype(np.int64)
    bad = n < min_bins
    S[bad] = COMPLEX_NAN
    var[bad] = np.nan
    desc = f"bins {first}-{last}" if depth_range is None else f"depths {top:g}-{bottom:g} m"
    if bad.all():
        raise InsufficientDataError(
            f"the reference layer ({desc}, pg >= {pg_min}) has fewer than {min_bins} "
            "valid bins in every ensemble; choose other bins or lower pg_min")
    if bad.mean() > 0.5:
        warnings.warn(f"the reference layer ({desc}) is missing in {bad.mean():.0%} "
                      "of ensembles", CalibrationQualityWarning, stacklevel=2)
    out = xr.Dataset(
        {
            "u_ship_water": ("time", -S.real, {"units": "m s-1", "long_name": "eastward ship velocity relative to the reference layer"}),
            "v_ship_water": ("time", -S.imag, {"units": "m s-1", "long_name": "northward ship velocity relative to the reference layer"}),
            "ref_n_bins": ("time", n.astype(np.int16), {"units": "1", "long_name": "valid bins in the reference layer"}),
            "ref_var": ("time", var, {"units": "m2 s-2", "long_name": "variance of the bins about the reference-layer mean (u and v summed)"}),
        },
        coords={"time": cruise["time"].values},
    )
    out.attrs = {"reference_bins": f"{first}-{last}", "first_bin": first, "last_bin": last,
                 "pg_min": float(pg_min), "min_bins": int(min_bins),
                 "depth_top": top, "depth_bottom": bottom}
    if cruise["depth"].ndim == 2 or depth_range is not None:
        out.attrs["reference_depths"] = f"{top:g}-{bottom:g} m (cells whose centres lie within, per ensemble)"
    return out
