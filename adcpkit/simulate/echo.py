"""Echo intensity of simulated raw pings, with the faults the amplitude edits are for: the bottom
echo, interference from another acoustic instrument, and a CTD wire in one beam on station.

Used by :func:`adcpkit.simulate.raw.write_raw_pings` with ``echo=True`` (it draws from its own
random stream, so that the rest of the simulation is the same with and without it).

The model [ASSUMPTION: no published single-ping amplitude model was at hand; the shape follows
what the UHDAS edits expect, pycurrents ``adcp/pingedit.py`` ``BottomEdit``]:

- **Water column**: ``160 − (20/0.45)·log10(d) − 0.05·r`` counts (``d`` the bin's distance in bin
  units, so that UHDAS's spreading compensation ``(20/0.45)·log10(d)`` flattens it; ``r`` in m),
  Gaussian noise of 2 counts, a noise floor of 40 counts; beyond the profiling range, the floor.
- **Bottom**: where the bottom is at most one bin beyond the last bin, a bump of 70 counts
  centred on the bin at the bottom's vertical distance, shaped as a Blackman window of half-width
  ``round((1 − cos θ)·d + 1)`` bins (the width UHDAS's bump detector looks for), the floor + 25
  counts below it.
- **Interference** (``interference_fraction`` of the pings): 2-5 consecutive bins of one beam
  get 50-90 counts more, and their beam velocity an error of 0.3-1.0 m/s (random sign): a spike
  against the neighbouring pings, which the ``ampfilt`` test is for.
- **Wire** (``wire=True``): while the ship is on station (speed below 0.3 m/s), the upper
  ``wire_bins`` bins of beam 1 see the wire: 30 counts more, and a beam velocity of 20 % of the
  water's (the wire does not move with the water), which biases the error velocity and the
  horizontal velocity there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["echo_intensity"]


def _blackman(hw: int) -> np.ndarray:
    x = np.linspace(-1.0, 1.0, 2 * hw + 1) * np.pi
    return 0.42 + 0.5 * np.cos(x) + 0.08 * np.cos(2 * x)


def echo_intensity(rng: np.random.Generator, beam: np.ndarray, distance_m: np.ndarray, bin_m: float,
                   bottom_m: np.ndarray, far: np.ndarray, ship_speed: np.ndarray, beam_angle_deg: float, *,
                   interference_fraction: float = 0.005, wire: bool = True,
                   wire_bins: int = 12) -> tuple[np.ndarray, np.ndarray, dict]:
    """Echo intensity of simulated pings and their beam velocities with interference and wire.

    Parameters
    ----------
    rng : numpy.random.Generator
        The echo's own random stream.
    beam : numpy.ndarray
        Beam velocities (n, nc, 4), m/s (NaN: bad); not modified.
    distance_m : numpy.ndarray
        Vertical distance of each bin centre below the transducer, m.
    bin_m : float
        Bin length, m.
    bottom_m : numpy.ndarray
        Depth of the bottom below the transducer at each ping, m.
    far : numpy.ndarray of bool
        Bins beyond the profiling range: per bin (nc,) or per ping-bin (n, nc).
    ship_speed : numpy.ndarray
        Ship speed over ground at each ping, m/s.
    beam_angle_deg : float
        Beam angle from the vertical, degrees.
    interference_fraction : float, keyword-only
        Fraction of pings with interference (dimensionless).
    wire : bool, keyword-only
        Simulate a wire in beam 1 on station.
    wire_bins : int, keyword-only
        Bins (from the top) the wire is seen in, bins.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, dict)
        Echo intensity (n, nc, 4) uint8, counts; the beam velocities with the faults; counts
        ``n_interference_pings``, ``n_wire_pings``.
    """
    n, nc, nb = beam.shape
    d = np.maximum(distance_m / bin_m, 0.5)  # distance in bin units
    amp = 160.0 - (20.0 / 0.45) * np.log10(d) - 0.05 * distance_m
    amp = np.broadcast_to(amp[None, :, None], (n, nc, nb)) + rng.normal(0.0, 2.0, (n, nc, nb))
    floor = 40.0 + rng.normal(0.0, 2.0, (n, nc, nb))
    amp = np.maximum(amp, floor)
    far = np.broadcast_to(far, amp.shape[:2])  # per bin (nc,) or per ping-bin (n, nc)
    amp[far] = floor[far]
    # the bottom
    cosb = np.cos(np.deg2rad(beam_angle_deg))
    kb = (bottom_m - distance_m[0]) / bin_m  # fractional bin index of the bottom
    seen = np.isfinite(kb) & (kb < nc + 1) & (kb > 1)
    below = seen[:, None] & (np.arange(nc)[None, :] > kb[:, None] + 1)
    amp[below] = floor[below] + 25.0
    for i in np.flatnonzero(seen):
        k = int(round(kb[i]))
        hw = max(1, int(round((1 - cosb) * (k + distance_m[0] / bin_m) + 1)))
        w = _blackman(hw)
        lo, hi = k - hw, k + hw + 1
        a, b = max(lo, 0), min(hi, nc)
        if a < b:
            amp[i, a:b, :] += 70.0 * w[a - lo:b - lo, None]
    out = beam.copy()
    # interference: a spike against the neighbouring pings in a few bins of one beam
    hit = np.flatnonzero(rng.uniform(size=n) < interference_fraction)
    for i in hit:
        k0 = int(rng.integers(1, max(nc - 6, 2)))
        kk = slice(k0, min(k0 + int(rng.integers(2, 6)), nc))
        b = int(rng.integers(0, nb))
        amp[i, kk, b] += rng.uniform(50.0, 90.0)
        out[i, kk, b] += rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])
    # a wire in beam 1 while on station
    n_wire = 0
    if wire:
        on = ship_speed < 0.3
        n_wire = int(on.sum())
        kw = slice(0, min(int(wire_bins), nc))
        amp[on, kw, 0] += 30.0
        out[on, kw, 0] *= 0.2
    return np.clip(np.rint(amp), 0, 255).astype(np.uint8), out, {
        "n_interference_pings": int(hit.size), "n_wire_pings": n_wire}
