"""Beam → instrument → earth for single pings, with each ping's own heading, pitch and roll."""

from __future__ import annotations

import numpy as np

from adcpkit.io.transform import beam_matrix, rotation_matrix
from adcpkit.stages.pings._helpers import PingAverageError

__all__ = ["earth_matrices", "earth_velocity"]


def earth_matrices(attrs: dict, heading, pitch, roll, *, alignment: float,
                   use_tilts: bool) -> tuple[np.ndarray, np.ndarray] | None:
    """The beam (or instrument) → earth matrices of single pings, for :func:`earth_velocity`
    (computed once for a batch's profiles and its bottom track).

    Parameters
    ----------
    attrs : dict
        Fixed-leader attributes of the file (coordinate system, beam angle and pattern,
        orientation, source file).
    heading : numpy.ndarray
        Gyro heading of each ping, degrees clockwise from true north.
    pitch, roll : numpy.ndarray
        Tilts of each ping, degrees (unused without `use_tilts`).
    alignment : float, keyword-only
        Transducer alignment EA, degrees clockwise from the bow to beam 3.
    use_tilts : bool, keyword-only
        Rotate by the ping's pitch and roll (gimbal pitch) as well.

    Returns
    -------
    (M, error_row) or None
        ``M`` (n, 3, 4) float32: the rotation of each ping times the first three rows of the
        beam matrix (east, north, up from the 4 beams, or from instrument x, y, z, error);
        ``error_row`` (4,) float32: the beam matrix's error-velocity row (unrotated). None for
        an earth-coordinate file (its velocities are used as recorded).

    Raises
    ------
    PingAverageError
        Coordinates other than beam, instrument or earth.
    """
    cs = attrs["coordinate_system"]
    if cs == "earth":
        return None
    if cs not in ("beam", "instrument"):
        raise PingAverageError(f"average_pings reads beam, instrument or earth coordinates; "
                               f"{attrs.get('source_file')} has {cs!r}")
    bm = (beam_matrix(float(attrs.get("beam_angle", 20.0)), attrs.get("beam_pattern", "convex"))
          if cs == "beam" else np.eye(4))
    m = rotation_matrix(np.asarray(heading, float) + alignment, pitch if use_tilts else 0.0,
                        roll if use_tilts else 0.0, orientation=attrs.get("orientation", "down"),
                        gimbal_pitch=use_tilts)
    # beam → instrument → earth in one product per ping: (R_p · B[:3]) applied to the 4 beams;
    # the error velocity is B[3] of the beams (unrotated)
    return np.matmul(m, bm[:3]).astype(np.float32), bm[3].astype(np.float32)


def earth_velocity(v: np.ndarray, matrices: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Velocities of single pings in earth coordinates (east, north, up, error).

    Parameters
    ----------
    v : numpy.ndarray
        Velocities (n, [nc,] 4) in the file's coordinates (beam, instrument or earth), m/s.
    matrices : tuple or None
        :func:`earth_matrices` of these pings (None: an earth-coordinate file).

    Returns
    -------
    numpy.ndarray of float32
        The same shape as `v`, m/s; earth-coordinate files as recorded (rotated by the
        acquisition system's heading).
    """
    v = np.asarray(v, np.float32)
    if matrices is None:  # earth coordinates
        return v
    M, error_row = matrices  # (n, 3, 4)
    out = np.empty(v.shape, np.float32)
    if v.ndim == 2:
        out[:, :3] = np.matmul(M, v[:, :, None])[..., 0]
    elif v.shape[1] < 2:  # one bin: a vector-matrix product per ping
        np.matmul(v, np.ascontiguousarray(np.swapaxes(M, -1, -2)), out=out[..., :3])
    else:  # one product per ping straight into the whole (contiguous) output: the transposed
        # matrices with a 4th column (its products then overwritten below), which BLAS runs in
        # half the time of a product into the strided first 3 columns (the same numbers)
        MT = np.empty((M.shape[0], 4, 4), np.float32)
        MT[:, :, :3] = np.swapaxes(M, -1, -2)
        MT[:, :, 3] = 0.0
        np.matmul(v, MT, out=out)
    # the error velocity on its own (a matrix-vector product: not the numbers of the column above)
    np.matmul(v, error_row, out=out[..., 3])
    return out
