"""Coordinate transforms of TRDI four-beam Janus ADCP velocities: beam -> instrument -> earth.

Entry points: :func:`beam_matrix`, :func:`instrument_from_beam`, :func:`beam_from_instrument`,
:func:`rotation_matrix`, :func:`earth_from_instrument`, :func:`instrument_from_earth`,
:func:`ship_from_instrument`, and for a :func:`~adcpkit.io.pd0.read_pd0` Dataset
:func:`earth_from_beam`.

Conventions (TRDI "ADCP Coordinate Transformation", written once):

- beam velocities are positive **toward** the transducer, beams 1-4 on the last axis;
- instrument coordinates ``X = c a (b1 - b2)``, ``Y = c a (b4 - b3)``,
  ``Z = b (b1 + b2 + b3 + b4)`` and the error velocity ``E = d (b1 + b2 - b3 - b4)``;
- ``a = 1 / (2 sin θ)``, ``b = 1 / (4 cos θ)``, ``d = a / sqrt(2)`` with θ the beam angle from
  the instrument axis, ``c = +1`` for convex and ``-1`` for concave transducers;
- the instrument -> earth rotation is ``M = H P R`` with heading clockwise from north (degrees),
  pitch and roll in degrees as the tilt sensors report them; for an up-looking instrument the
  roll is increased by 180 degrees; with ``gimbal_pitch`` the pitch is corrected as
  ``atan(tan(pitch) cos(roll))`` (the TRDI correction for the internal tilt sensor);
- earth coordinates are (east, north, up, error); ship coordinates (starboard, forward, up,
  error) are the rotation by the transducer alignment EA alone.

All functions take and return plain arrays (last axis the beams or components) and never modify
their inputs; :func:`earth_from_beam` returns a new Dataset.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.exceptions import AdcpkitError

__all__ = [
    "TransformError",
    "beam_matrix",
    "instrument_from_beam",
    "beam_from_instrument",
    "rotation_matrix",
    "earth_from_instrument",
    "instrument_from_earth",
    "ship_from_instrument",
    "earth_from_beam",
]


class TransformError(AdcpkitError):
    """A transform was asked of data in the wrong coordinate system or with bad geometry."""


def beam_matrix(beam_angle: float, beam_pattern: Literal["convex", "concave"] = "convex") -> np.ndarray:
    """The 4 x 4 beam -> instrument matrix (rows X, Y, Z, error).

    Parameters
    ----------
    beam_angle : float
        Beam angle from the instrument axis, degrees (20 for Workhorse, 30 for Ocean Surveyor).
    beam_pattern : {"convex", "concave"}
        Transducer head shape.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ``instrument = matrix @ beam``.
    """
    if not 0.0 < float(beam_angle) < 90.0:
        raise TransformError(f"beam_angle must be in (0, 90) degrees; found {beam_angle!r}")
    if beam_pattern not in ("convex", "concave"):
        raise TransformError(f"beam_pattern must be 'convex' or 'concave'; found {beam_pattern!r}")
    th = np.deg2rad(float(beam_angle))
    a = 1.0 / (2.0 * np.sin(th))
    b = 1.0 / (4.0 * np.cos(th))
    c = 1.0 if beam_pattern == "convex" else -1.0
    d = a / np.sqrt(2.0)
    return np.array([[c * a, -c * a, 0.0, 0.0],
                     [0.0, 0.0, -c * a, c * a],
                     [b, b, b, b],
                     [d, d, -d, -d]])


def instrument_from_beam(beam_velocity, beam_angle: float,
                         beam_pattern: Literal["convex", "concave"] = "convex", *,
                         three_beam: bool = False) -> np.ndarray:
    """Beam velocities to instrument (X, Y, Z, error) velocities.

    Parameters
    ----------
    beam_velocity : array-like, shape (..., 4)
        Beam velocities, m/s, positive toward the transducer; NaN where bad.
    beam_angle : float
        Beam angle from the instrument axis, degrees.
    beam_pattern : {"convex", "concave"}
        Transducer head shape.
    three_beam : bool, keyword-only
        Where exactly one beam is NaN, solve with the other three by assuming zero error
        velocity (the error component is then NaN). Default False: any NaN beam gives NaN.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        X, Y, Z velocities and error velocity, m/s.
    """
    v = np.asarray(beam_velocity, dtype=float)
    if v.shape[-1:] != (4,):
        raise TransformError(f"beam_velocity must have 4 beams on its last axis; found shape {v.shape}")
    m = beam_matrix(beam_angle, beam_pattern)
    bad = np.isnan(v)
    one = bad.sum(axis=-1) == 1
    if three_beam and one.any():
        v = v.copy()
        b1, b2, b3, b4 = (v[..., k] for k in range(4))
        fill = np.stack([b3 + b4 - b2, b3 + b4 - b1, b1 + b2 - b4, b1 + b2 - b3], axis=-1)
        rows = one[..., None] & bad
        v[rows] = fill[rows]
    out = v @ m.T
    if three_beam and one.any():
        out[..., 3] = np.where(one, np.nan, out[..., 3])
    return out


def beam_from_instrument(instrument_velocity, beam_angle: float,
                         beam_pattern: Literal["convex", "concave"] = "convex") -> np.ndarray:
    """Instrument (X, Y, Z, error) velocities to beam velocities: the inverse of
    :func:`instrument_from_beam`.

    Parameters
    ----------
    instrument_velocity : array-like, shape (..., 4)
        X, Y, Z and error velocity, m/s (use error 0 for consistent beams).
    beam_angle : float
        Beam angle from the instrument axis, degrees.
    beam_pattern : {"convex", "concave"}
        Transducer head shape.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Beam velocities, m/s, positive toward the transducer.
    """
    v = np.asarray(instrument_velocity, dtype=float)
    if v.shape[-1:] != (4,):
        raise TransformError(f"instrument_velocity must have 4 components; found shape {v.shape}")
    return v @ np.linalg.inv(beam_matrix(beam_angle, beam_pattern)).T


def rotation_matrix(heading, pitch, roll, *, orientation: Literal["down", "up"] = "down",
                    gimbal_pitch: bool = True) -> np.ndarray:
    """Instrument -> earth rotation matrices ``M = H P R`` (TRDI convention).

    Parameters
    ----------
    heading : array-like
        Heading of the instrument's Y axis (beam 3), degrees clockwise from north (include the
        transducer alignment EA here when the heading is the ship's).
    pitch : array-like
        Pitch (tilt 1), degrees, as the tilt sensor reports it.
    roll : array-like
        Roll (tilt 2), degrees, as the tilt sensor reports it.
    orientation : {"down", "up"} or array-like of them, keyword-only
        Instrument orientation; up-looking adds 180 degrees to the roll. An array (for example
        the per-ensemble ``orientation`` of a PD0 Dataset) broadcasts with the angles.
    gimbal_pitch : bool, keyword-only
        Replace pitch by ``atan(tan(pitch) cos(roll))`` (default True, TRDI's correction for the
        internal tilt sensor; use False for pitch from an external attitude sensor).

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        ``earth = M @ instrument`` for the broadcast shape of the inputs.
    """
    orient = np.asarray(orientation).astype(str)
    if not np.isin(orient, ("down", "up")).all():
        bad = sorted(set(orient[~np.isin(orient, ("down", "up"))].ravel().tolist()))
        raise TransformError(f"orientation must be 'down' or 'up'; found {bad!r}")
    h, p, r, up = np.broadcast_arrays(*(np.deg2rad(np.asarray(x, dtype=float)) for x in (heading, pitch, roll)),
                                      orient == "up")
    if gimbal_pitch:
        p = np.arctan(np.tan(p) * np.cos(r))
    r = np.where(up, r + np.pi, r)
    ch, sh, cp, sp, cr, sr = np.cos(h), np.sin(h), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    m = np.empty(h.shape + (3, 3))
    m[..., 0, 0] = ch * cr + sh * sp * sr
    m[..., 0, 1] = sh * cp
    m[..., 0, 2] = ch * sr - sh * sp * cr
    m[..., 1, 0] = -sh * cr + ch * sp * sr
    m[..., 1, 1] = ch * cp
    m[..., 1, 2] = -sh * sr - ch * sp * cr
    m[..., 2, 0] = -cp * sr
    m[..., 2, 1] = sp
    m[..., 2, 2] = cp * cr
    return m


def _rotate(vel, m: np.ndarray, inverse: bool) -> np.ndarray:
    v = np.asarray(vel, dtype=float)
    if v.shape[-1] not in (3, 4):
        raise TransformError(f"velocity must have 3 or 4 components on its last axis; found {v.shape}")
    xyz = v[..., :3]
    mm = np.swapaxes(m, -1, -2) if inverse else m
    if mm.ndim == 2:
        out3 = xyz @ mm.T
    else:
        # m has the leading (time) shape; velocities may have extra axes between (cells)
        extra = xyz.ndim - 1 - (mm.ndim - 2)
        mexp = mm.reshape(mm.shape[:-2] + (1,) * extra + (3, 3))
        out3 = np.einsum("...ij,...j->...i", mexp, xyz)
    out = np.array(v, dtype=float, copy=True)
    out[..., :3] = out3
    return out


def earth_from_instrument(instrument_velocity, heading, pitch, roll, *, alignment: float = 0.0,
                          orientation: Literal["down", "up"] = "down",
                          gimbal_pitch: bool = True) -> np.ndarray:
    """Instrument (X, Y, Z[, error]) velocities to earth (east, north, up[, error]).

    Parameters
    ----------
    instrument_velocity : array-like, shape (n, ..., 3 or 4)
        Instrument-frame velocities, m/s; the error component (if any) passes through.
    heading : array-like, shape (n,) or scalar
        Heading, degrees clockwise from north, of the heading reference (compass or gyro).
    pitch, roll : array-like, shape (n,) or scalar
        Tilts, degrees.
    alignment : float, keyword-only
        Transducer alignment EA, degrees clockwise: the instrument's heading is
        ``heading + alignment`` (0 for the instrument's own compass).
    orientation : {"down", "up"}, keyword-only
        Instrument orientation.
    gimbal_pitch : bool, keyword-only
        See :func:`rotation_matrix`.

    Returns
    -------
    numpy.ndarray
        Same shape as the input: east, north, up (and error) velocities, m/s.
    """
    m = rotation_matrix(np.asarray(heading, float) + float(alignment), pitch, roll,
                        orientation=orientation, gimbal_pitch=gimbal_pitch)
    return _rotate(instrument_velocity, m, inverse=False)


def instrument_from_earth(earth_velocity, heading, pitch, roll, *, alignment: float = 0.0,
                          orientation: Literal["down", "up"] = "down",
                          gimbal_pitch: bool = True) -> np.ndarray:
    """Earth velocities back to instrument coordinates: the inverse of
    :func:`earth_from_instrument` (same parameters, same units)."""
    m = rotation_matrix(np.asarray(heading, float) + float(alignment), pitch, roll,
                        orientation=orientation, gimbal_pitch=gimbal_pitch)
    return _rotate(earth_velocity, m, inverse=True)


def ship_from_instrument(instrument_velocity, alignment: float, pitch=0.0, roll=0.0, *,
                         orientation: Literal["down", "up"] = "down",
                         gimbal_pitch: bool = True) -> np.ndarray:
    """Instrument velocities to ship coordinates (starboard, forward, up[, error]).

    Parameters
    ----------
    instrument_velocity : array-like, shape (n, ..., 3 or 4)
        Instrument-frame velocities, m/s.
    alignment : float
        Transducer alignment EA, degrees clockwise from the ship's bow to beam 3.
    pitch, roll : array-like or float
        Tilts, degrees (0 for a hull-fixed transducer referenced to the ship).
    orientation : {"down", "up"}, keyword-only
        Instrument orientation.
    gimbal_pitch : bool, keyword-only
        See :func:`rotation_matrix`.

    Returns
    -------
    numpy.ndarray
        Ship-frame velocities, m/s.
    """
    return earth_from_instrument(instrument_velocity, 0.0, pitch, roll, alignment=alignment,
                                 orientation=orientation, gimbal_pitch=gimbal_pitch)


def earth_from_beam(ds: xr.Dataset, *, heading: xr.DataArray | np.ndarray | None = None,
                    alignment: float | None = None, three_beam: bool = False,
                    use_tilts: bool = True) -> xr.Dataset:
    """Rotate the ``velocity`` and ``bt_velocity`` of a :func:`~adcpkit.io.pd0.read_pd0` Dataset
    from beam (or instrument) coordinates to earth coordinates.

    Parameters
    ----------
    ds : xarray.Dataset
        A PD0 Dataset with attribute ``coordinate_system`` "beam" or "instrument" and the
        attributes ``beam_angle`` (degrees), ``beam_pattern``, ``orientation``,
        ``heading_alignment`` (EA, degrees); not modified. A per-ensemble ``orientation``
        variable (time), when present, takes precedence over the attribute.
    heading : xarray.DataArray or array-like, shape (time,), optional, keyword-only
        Heading of choice, degrees clockwise from north (for example the ship's gyro). Default:
        the instrument's own ``heading`` variable.
    alignment : float, optional, keyword-only
        Transducer alignment added to `heading`, degrees. Default: the file's EA
        (``heading_alignment``) when `heading` is given, 0 when the instrument's own compass
        heading is used (it already points along beam 3).
    three_beam : bool, keyword-only
        Use three-beam solutions where one beam is bad (see :func:`instrument_from_beam`).
    use_tilts : bool, keyword-only
        Use the recorded pitch and roll (default True); False rotates by heading only.

    Returns
    -------
    xarray.Dataset
        A copy with ``velocity`` (and ``bt_velocity``) as east, north, up, error on ``beam``
        1-4, attribute ``coordinate_system`` "earth" and the heading source and alignment
        recorded in ``transform_history``.
    """
    cs = ds.attrs.get("coordinate_system")
    if cs not in ("beam", "instrument"):
        raise TransformError(f"earth_from_beam needs beam or instrument coordinates; the Dataset "
                             f"has coordinate_system={cs!r}")
    if ds.sizes.get("beam") != 4:
        raise TransformError(f"earth_from_beam needs 4 beams; found {ds.sizes.get('beam')}")
    angle = float(ds.attrs.get("beam_angle", 20.0))
    pattern = ds.attrs.get("beam_pattern", "convex")
    # each ensemble with its own beam facing (the per-ensemble variable of read_pd0)
    orient = ds["orientation"].values if "orientation" in ds else ds.attrs.get("orientation", "down")
    if heading is None:
        hdg = ds["heading"].values
        align = 0.0 if alignment is None else float(alignment)
        source = "instrument heading"
    else:
        hdg = np.asarray(heading.values if isinstance(heading, xr.DataArray) else heading, float)
        if hdg.shape != (ds.sizes["time"],):
            raise TransformError(f"heading must have shape ({ds.sizes['time']},); found {hdg.shape}")
        align = float(ds.attrs.get("heading_alignment", 0.0)) if alignment is None else float(alignment)
        source = "caller's heading"
    pitch = ds["pitch"].values if use_tilts else 0.0
    roll = ds["roll"].values if use_tilts else 0.0
    out = ds.copy()
    for name in ("velocity", "bt_velocity"):
        if name not in ds:
            continue
        var = ds[name]
        dims = var.dims
        v = var.transpose("time", ..., "beam").values.astype(float)
        if cs == "beam":
            v = instrument_from_beam(v, angle, pattern, three_beam=three_beam)
        e = earth_from_instrument(v, hdg, pitch, roll, alignment=align, orientation=orient,
                                  gimbal_pitch=use_tilts)
        new = xr.DataArray(e.astype(var.dtype), dims=var.transpose("time", ..., "beam").dims,
                           attrs=dict(var.attrs)).transpose(*dims)
        new.attrs["long_name"] = (f"{'bottom-track ' if name == 'bt_velocity' else ''}velocity in "
                                  f"earth coordinates (beam 1-4 = east, north, up, error)")
        out[name] = new
    out.attrs["coordinate_system"] = "earth"
    out.attrs["transform_history"] = (
        f"{ds.attrs.get('transform_history', '')}{'; ' if 'transform_history' in ds.attrs else ''}"
        f"earth_from_beam from {cs}: {source} + alignment {align:g} degrees, tilts "
        f"{'used' if use_tilts else 'not used'}, three_beam={three_beam}")
    return out
