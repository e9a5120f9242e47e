"""An independent beam-to-earth computation for the reader tests, written from the TRDI
"ADCP Coordinate Transformation" formulas (P/N 951-6079-00), not by calling adcpkit.

Beam to instrument (4-beam Janus, beam velocities positive toward the transducer, convex head):
``X = a (b1 - b2)``, ``Y = a (b4 - b3)``, ``Z = b (b1 + b2 + b3 + b4)``,
``E = d (b1 + b2 - b3 - b4)`` with ``a = 1 / (2 sin θ)``, ``b = 1 / (4 cos θ)``,
``d = a / sqrt 2``. Instrument to earth: ``M = H P R`` as the three elementary matrices of the
document, heading H (+ EA) clockwise, pitch corrected for the gimbal-less tilt sensor
``P' = atan(tan P cos R)``, roll + 180 degrees for an up-looking instrument.
"""

from __future__ import annotations

import math

import numpy as np


def instrument_from_beam_rdi(beam, angle_deg: float, convex: bool = True) -> np.ndarray:
    """(..., 4) beam velocities -> (..., 4) X, Y, Z, E (m/s)."""
    b1, b2, b3, b4 = (np.asarray(beam, float)[..., k] for k in range(4))
    th = math.radians(angle_deg)
    a = 1.0 / (2.0 * math.sin(th))
    b = 1.0 / (4.0 * math.cos(th))
    d = a / math.sqrt(2.0)
    c = 1.0 if convex else -1.0
    return np.stack([c * a * (b1 - b2), c * a * (b4 - b3), b * (b1 + b2 + b3 + b4),
                     d * (b1 + b2 - b3 - b4)], axis=-1)


def earth_matrix_rdi(heading: float, pitch: float, roll: float, up: bool = False) -> np.ndarray:
    """The 3 x 3 instrument -> earth matrix ``H @ P @ R`` for one ensemble (degrees)."""
    h, p, r = (math.radians(x) for x in (heading, pitch, roll))
    p = math.atan(math.tan(p) * math.cos(r))
    if up:
        r += math.pi
    H = np.array([[math.cos(h), math.sin(h), 0.0], [-math.sin(h), math.cos(h), 0.0], [0.0, 0.0, 1.0]])
    P = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)], [0.0, math.sin(p), math.cos(p)]])
    R = np.array([[math.cos(r), 0.0, math.sin(r)], [0.0, 1.0, 0.0], [-math.sin(r), 0.0, math.cos(r)]])
    return H @ P @ R


def earth_from_beam_rdi(beam, heading, pitch, roll, angle_deg: float, *, ea: float = 0.0,
                        up: bool = False) -> np.ndarray:
    """(time, ..., 4) beam velocities -> east, north, up, error, ensemble by ensemble."""
    beam = np.asarray(beam, float)
    out = np.empty_like(beam)
    for i in range(beam.shape[0]):
        inst = instrument_from_beam_rdi(beam[i], angle_deg)
        m = earth_matrix_rdi(float(heading[i]) + ea, float(pitch[i]), float(roll[i]), up)
        out[i, ..., :3] = inst[..., :3] @ m.T
        out[i, ..., 3] = inst[..., 3]
    return out
