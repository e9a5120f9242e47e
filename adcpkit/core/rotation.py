"""Non-destructive rotation of a cruise (method notes §6.3).

``U_new = A·e^{i·φ}·e^{i·dh(t)}·U_old`` for water (all bins) and bottom track, complex
east + i·north, angles counter-clockwise in degrees. The input Dataset is never modified; the
returned Dataset records what was applied so that rotations compose (amplitudes multiply,
angles add) and can be undone:

- attrs ``rotation_amplitude`` and ``rotation_phase_deg``: the accumulated constant factor;
- variable ``heading_correction`` (time, degrees): the accumulated time-varying angle dh;
- variable ``heading_correction_source`` (time, int8): 0 attitude, 1 interpolated, 2 model
  (when a heading correction with source flags was applied);
- a line in ``history`` per call.

:func:`unrotate` returns the cruise as recorded, by applying the inverse of the accumulated
factors (a recomputation from the recorded values, not an undo log).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.missing import complex_from_uv
from adcpkit.core.schema import append_history

__all__ = ["rotate", "unrotate", "rotation_applied"]

_SOURCE_ATTRS = {
    "long_name": "source of the heading correction",
    "flag_values": np.array([0, 1, 2], dtype=np.int8),
    "flag_meanings": "attitude interpolated model",
    "units": "1",
}


def _dh_values(cruise: xr.Dataset, dh) -> tuple[np.ndarray, np.ndarray | None]:
    source = None
    if hasattr(dh, "dh") and hasattr(dh, "source"):  # a HeadingCorrection result
        source = np.asarray(dh.source.values if hasattr(dh.source, "values") else dh.source)
        dh = dh.dh
    if isinstance(dh, xr.DataArray):
        if "time" in dh.dims and not np.array_equal(dh["time"].values, cruise["time"].values):
            raise ValueError("heading correction times do not match the cruise ensembles; "
                             "compute it from this cruise (or reindex it to cruise.time)")
        dh = dh.values
    dh = np.broadcast_to(np.asarray(dh, dtype=float), (cruise.sizes["time"],)).copy()
    if not np.isfinite(dh).all():
        n = int((~np.isfinite(dh)).sum())
        raise ValueError(f"heading correction has {n} missing value(s); fill the gaps "
                         "(adcpkit.stages.heading fills them by interpolation or a model) before rotating")
    return dh, source


def rotation_applied(cruise: xr.Dataset) -> tuple[float, float, np.ndarray]:
    """The accumulated rotation recorded in `cruise`: (amplitude, phase_deg, dh_deg per ensemble).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, rotated or not.
    """
    amp = float(cruise.attrs.get("rotation_amplitude", 1.0))
    phase = float(cruise.attrs.get("rotation_phase_deg", 0.0))
    if "heading_correction" in cruise:
        dh = cruise["heading_correction"].values.astype(float)
    else:
        dh = np.zeros(cruise.sizes["time"])
    return amp, phase, dh


def rotate(cruise: xr.Dataset, *, amplitude: float = 1.0, phase_deg: float = 0.0, dh=None,
           water: bool = True, bottom: bool = True) -> xr.Dataset:
    """Rotate and scale the velocities of a cruise; return a new Dataset.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset; not modified.
    amplitude : float, keyword-only
        Scale factor A that multiplies the velocities (dimensionless; default 1).
    phase_deg : float, keyword-only
        Constant angle φ, degrees counter-clockwise (default 0).
    dh : HeadingCorrection, DataArray or array, keyword-only
        Time-varying heading correction dh = gyro − accurate heading, degrees, one per ensemble,
        applied as the counter-clockwise rotation e^{+i·dh}. A
        :class:`~adcpkit.stages.heading.HeadingCorrection` also carries its source flags and its
        per-ensemble uncertainty ``dh_se`` (recorded as ``heading_correction_se``, degrees,
        root-sum-square with any earlier one).
    water, bottom : bool, keyword-only
        Rotate the water-track (``u``, ``v``) and bottom-track (``bt_u``, ``bt_v``) velocities.

    Returns
    -------
    xarray.Dataset
        The rotated cruise with the accumulated rotation recorded (module docstring).
    """
    if not np.isfinite(amplitude) or amplitude <= 0:
        raise ValueError(f"amplitude must be a positive number; found {amplitude!r}")
    if not np.isfinite(phase_deg):
        raise ValueError(f"phase_deg must be finite; found {phase_deg!r}")
    if dh is None:
        dh_vals, source = np.zeros(cruise.sizes["time"]), None
    else:
        dh_vals, source = _dh_values(cruise, dh)
    targets = " and ".join(t for t, on in (("water", water), ("bottom", bottom)) if on) or "none"
    if cruise.attrs.get("rotation_targets", targets) != targets:
        raise ValueError(f"the cruise was rotated for {cruise.attrs['rotation_targets']!r}; a rotation "
                         f"of {targets!r} would not compose with it (unrotate first)")
    dh_se = None
    if dh is not None and getattr(dh, "dh_se", None) is not None:
        dh_se = np.asarray(dh.dh_se.values if hasattr(dh.dh_se, "values") else dh.dh_se, float)
    factor = amplitude * np.exp(1j * np.deg2rad(phase_deg + dh_vals))
    new = {}  # one update of the copy at the end: each Dataset.__setitem__ is a merge
    pairs = ([("u", "v")] if water else []) + ([("bt_u", "bt_v")] if bottom and "bt_u" in cruise else [])
    for un, vn in pairs:
        U = complex_from_uv(cruise[un].values, cruise[vn].values)
        f = factor.reshape((-1,) + (1,) * (U.ndim - 1))
        W = f * U
        for name, part in ((un, W.real), (vn, W.imag)):
            var = cruise[name].variable
            new[name] = xr.Variable(var.dims, part.astype(var.dtype), dict(var.attrs))  # no encoding
    a0, p0, dh0 = rotation_applied(cruise)
    if dh is not None or "heading_correction" in cruise:
        new["heading_correction"] = xr.Variable("time", dh0 + dh_vals, {
            "units": "degree",
            "long_name": "accumulated heading correction applied (gyro minus accurate heading), "
                         "counter-clockwise rotation e^{+i dh}"})
    if source is not None:
        new["heading_correction_source"] = xr.Variable("time", source.astype(np.int8), dict(_SOURCE_ATTRS))
    if dh_se is not None:
        se0 = cruise["heading_correction_se"].values if "heading_correction_se" in cruise else 0.0
        new["heading_correction_se"] = xr.Variable("time", np.hypot(se0, dh_se), {
            "units": "degree",
            "long_name": "standard uncertainty of the accumulated heading correction"})
    out = cruise.copy()
    out.update(new)
    out.attrs = dict(cruise.attrs)
    out.attrs["rotation_amplitude"] = a0 * amplitude
    out.attrs["rotation_phase_deg"] = p0 + phase_deg
    out.attrs["rotation_targets"] = targets
    desc = f"amplitude={amplitude!r}, phase_deg={phase_deg!r}"
    if dh is not None:
        desc += f", dh=<{dh_vals.size} values, mean {np.mean(dh_vals):.3f} deg>"
    if not (water and bottom):
        desc += f", water={water}, bottom={bottom}"
    return append_history(out, f"adcpkit.core.rotation.rotate({desc})")


def unrotate(cruise: xr.Dataset) -> xr.Dataset:
    """Undo every rotation recorded in `cruise`; return the velocities as recorded.

    Parameters
    ----------
    cruise : xarray.Dataset
        A rotated cruise (from :func:`rotate`); not modified.
    """
    amp, phase, dh = rotation_applied(cruise)
    targets = cruise.attrs.get("rotation_targets", "water and bottom")
    inv = rotate(cruise, amplitude=1.0 / amp, phase_deg=-phase, dh=-dh,
                 water="water" in targets, bottom="bottom" in targets)
    inv = inv.drop_vars(["heading_correction", "heading_correction_source"], errors="ignore")
    for key in ("rotation_amplitude", "rotation_phase_deg", "rotation_targets"):
        inv.attrs.pop(key, None)
    return append_history(inv, "adcpkit.core.rotation.unrotate()")
