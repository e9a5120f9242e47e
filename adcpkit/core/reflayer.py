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

from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError

__all__ = ["reference_layer"]


def reference_layer(cruise: xr.Dataset, *, bins: tuple[int, int] = (5, 20), pg_min: float = 30.0,
                    min_bins: int = 3) -> xr.Dataset:
    """Ship velocity relative to the water per ensemble, from a reference layer of bins.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md); ``u``, ``v`` as recorded or already rotated.
    bins : (int, int), keyword-only
        First and last bin of the layer, 1-based, inclusive (default 5–20 as [P10]).
    pg_min : float, keyword-only
        Bins with percent good below this are excluded, percent (default 30; ignored when the
        cruise has no ``pg``).
    min_bins : int, keyword-only
        Fewer valid bins than this gives NaN for the ensemble (default 3).

    Returns
    -------
    xarray.Dataset
        On ``time``: ``u_ship_water``, ``v_ship_water`` (m/s, ship velocity relative to the
        reference layer, ``U_R = −S``), ``ref_n_bins`` (valid bins), ``ref_var``
        ((m/s)², mean squared deviation of the bins from the layer mean, u and v summed) and
        the layer's ``depth_top``/``depth_bottom`` in attrs with the parameters.
    """
    first, last = bins
    n_cells = cruise.sizes["depth_cell"]
    if not (1 <= first <= last <= n_cells):
        if 1 <= first <= last:  # a legal layer the profile is too short for (e.g. 5-20 in 16 bins)
            raise InsufficientDataError(
                f"reference bins {tuple(bins)} do not fit the {n_cells} bins of the cruise; give "
                f"a reference layer inside 1-{n_cells} (reference_bins, 1-based, first <= last)")
        raise ValueError(f"reference bins {bins} do not fit the {n_cells} bins of the cruise; "
                         "give (first, last), 1-based, first <= last")
    sel = slice(first - 1, last)
    u = cruise["u"].values[:, sel].astype(float)
    v = cruise["v"].values[:, sel].astype(float)
    good = np.isfinite(u) & np.isfinite(v)
    if "pg" in cruise:
        good &= cruise["pg"].values[:, sel] >= pg_min
    n = good.sum(axis=1)
    u = np.where(good, u, 0.0)
    v = np.where(good, v, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        su = u.sum(axis=1) / n
        sv = v.sum(axis=1) / n
        var = (np.where(good, (u - su[:, None]) ** 2 + (v - sv[:, None]) ** 2, 0.0).sum(axis=1) / n)
    bad = n < min_bins
    su[bad] = sv[bad] = var[bad] = np.nan
    if bad.all():
        raise InsufficientDataError(
            f"the reference layer (bins {first}-{last}, pg >= {pg_min}) has fewer than {min_bins} "
            "valid bins in every ensemble; choose other bins or lower pg_min")
    if bad.mean() > 0.5:
        warnings.warn(f"the reference layer (bins {first}-{last}) is missing in {bad.mean():.0%} "
                      "of ensembles", CalibrationQualityWarning, stacklevel=2)
    depth = cruise["depth"].values
    out = xr.Dataset(
        {
            "u_ship_water": ("time", -su, {"units": "m s-1", "long_name": "eastward ship velocity relative to the reference layer"}),
            "v_ship_water": ("time", -sv, {"units": "m s-1", "long_name": "northward ship velocity relative to the reference layer"}),
            "ref_n_bins": ("time", n.astype(np.int16), {"units": "1", "long_name": "valid bins in the reference layer"}),
            "ref_var": ("time", var, {"units": "m2 s-2", "long_name": "variance of the bins about the reference-layer mean (u and v summed)"}),
        },
        coords={"time": cruise["time"].values},
    )
    out.attrs = {"reference_bins": f"{first}-{last}", "first_bin": first, "last_bin": last,
                 "pg_min": float(pg_min), "min_bins": int(min_bins),
                 "depth_top": float(depth[first - 1]), "depth_bottom": float(depth[last - 1])}
    return out
