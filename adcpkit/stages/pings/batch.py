"""A batch of pings processed: earth velocities with each ping's heading and tilts, the edit
codes of every ping-bin, the accepted bottom track."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from adcpkit.core.missing import COMPLEX_NAN, complex_from_uv, complex_missing
from adcpkit.stages.pings.editing import PingEditOptions, edit_codes
from adcpkit.stages.pings.reading import PingArrays
from adcpkit.stages.pings.transform import earth_matrices, earth_velocity

__all__ = ["PingBatch", "process_pings"]


@dataclass
class PingBatch:
    """Per-ping products of one batch (arrays on the ping axis)."""

    utc: np.ndarray  # int64 ns
    gyro: np.ndarray  # degrees
    dh: np.ndarray  # degrees, NaN where no accurate heading
    U: np.ndarray  # complex64 (n, nc): earth velocity, gyro heading (water relative to ship)
    code: np.ndarray  # int8 (n, nc): 0 accepted, k = 1 + index in EDIT_TESTS of the first failure
    bt: np.ndarray  # complex128 (n,): ship over ground, gyro heading; NaN where rejected
    bt_depth: np.ndarray  # m
    error: np.ndarray  # float32 (n, nc): error velocity, m/s
    amp: np.ndarray  # uint8 (n, nc, beams) echo intensity, counts; (n, 0, 0) when the file has none

    def take(self, sel) -> PingBatch:
        """The pings `sel` (an index array or mask)."""
        return PingBatch(*(getattr(self, f.name)[sel] for f in fields(self)))

    @staticmethod
    def cat(parts: list[PingBatch]) -> PingBatch:
        """The batches `parts` one after the other."""
        if len(parts) == 1:
            return parts[0]
        if len({p.amp.shape[1:] for p in parts}) > 1:  # some without echo intensity: none for all
            parts = [replace(p, amp=np.zeros((p.utc.size, 0, 0), np.uint8)) for p in parts]
        return PingBatch(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(PingBatch)))


def _bt_ranges(bt_range: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(shallowest beam range, mean range where at least 3 beams have one) of each ping, m."""
    r = bt_range.astype(float)
    nvalid = np.isfinite(r).sum(axis=1)
    # numpy's nanmin and nanmean (the same numbers) without their all-NaN warnings: no warnings
    # filter, which is global and this runs beside the main thread
    rmin = np.fmin.reduce(r, axis=1)
    nan = np.isnan(r)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(nan, 0.0, r).sum(axis=1) / (~nan).sum(axis=1, dtype=np.intp)
    depth = np.where(nvalid >= min(3, r.shape[1]), mean, np.nan)
    return rmin, depth


def process_pings(pings: PingArrays, utc: np.ndarray, gyro: np.ndarray, dh: np.ndarray, *, attrs: dict,
                  cell_distance: np.ndarray, alignment: float, use_tilts: bool,
                  edit: PingEditOptions) -> PingBatch:
    """Earth velocities, edit codes and bottom track of a batch of pings.

    Parameters
    ----------
    pings : PingArrays
        The recorded arrays of the pings.
    utc : numpy.ndarray of int64
        UTC of each ping, ns.
    gyro : numpy.ndarray
        Gyro heading of each ping (the rotation's heading), degrees clockwise from true north.
    dh : numpy.ndarray
        Heading correction gyro − accurate of each ping, degrees (NaN: none).
    attrs : dict, keyword-only
        Fixed-leader attributes of the file.
    cell_distance : numpy.ndarray, keyword-only
        Distance of each bin centre from the transducer, m.
    alignment : float, keyword-only
        Transducer alignment EA, degrees clockwise from the bow to beam 3.
    use_tilts : bool, keyword-only
        Use each ping's pitch and roll in the rotation.
    edit : PingEditOptions, keyword-only
        The editing thresholds, family defaults resolved.

    Returns
    -------
    PingBatch
    """
    vel = np.asarray(pings.velocity, np.float32)
    n = vel.shape[0]
    # the matrices of the pings once, for their profiles and their bottom track
    mats = earth_matrices(attrs, gyro, pings.pitch, pings.roll, alignment=alignment, use_tilts=use_tilts)
    e = earth_velocity(vel, mats)
    bt = np.full(n, COMPLEX_NAN)
    btd = np.full(n, np.nan)
    rmin = None
    if pings.bt_range is not None:
        rmin, btd = _bt_ranges(pings.bt_range)
    code = edit_codes(vel, e, pings.correlation, pings.percent_good, rmin, attrs, cell_distance, edit)
    U = complex_from_uv(e[..., 0], e[..., 1], np.complex64)
    amp = (np.asarray(pings.amplitude, np.uint8) if pings.amplitude is not None
           else np.zeros((n, 0, 0), np.uint8))
    if pings.bt_velocity is not None:
        bv = pings.bt_velocity.astype(float)
        if bv.shape[1] == 4:
            be = earth_velocity(bv, mats)
            ok = np.isfinite(bv).all(axis=1) & np.isfinite(be[:, :2]).all(axis=1)
            with np.errstate(invalid="ignore"):
                ok &= ~(np.abs(be[:, 3]) > edit.bt_error_velocity_max)
            bt = complex_missing(-(be[:, 0] + 1j * be[:, 1]), ok)
    return PingBatch(utc=utc, gyro=gyro, dh=dh, U=U, code=code, bt=bt, bt_depth=btd,
                     error=np.asarray(e[..., 3], np.float32), amp=amp)
