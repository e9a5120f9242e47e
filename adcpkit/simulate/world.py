"""World transforms of the simulator: the same cruise rotated, mirrored, or with east and north
swapped, for tests that need no truth (issue 18 §1).

A calibration must not depend on which way the world is turned. :class:`WorldTransform` turns
the **simulated world**, not the output files: the ship's track and velocity, its true heading,
the ocean currents, the gyro error, the misalignment φ, the antenna offset β, the lever arm and
(for raw pings) the transducer alignment, the ship's roll and the labels of the two athwartship
beams; the sensors then measure the transformed world with their own models. The random draws
are the same as for the untransformed world, and each sensor's noise is transformed like the
quantity it perturbs: the ensemble velocities, bottom track and GPS errors (east + i north) as
vectors, the attitude heading noise as an angle, the beam noise of raw pings by the beam
permutation. The noise of a sensor is separated from its signal by a second, noise-free call
with a copy of its random state (:func:`noise_transformed`), so this works for any additive
noise model of :mod:`adcpkit.simulate.sensors`.

The transform ``z → e^{iθ}·z`` (rotation by θ counter-clockwise) or ``z → e^{iθ}·(−z̄)``
(mirror east ↔ west, then rotate) acts on horizontal vectors ``z = east + i·north``:

- velocities and position errors: ``e^{iθ}·z``; mirrored ``e^{iθ}·(−z̄)``;
- compass headings h (clockwise from north): ``h − θ``; mirrored ``−h − θ``;
- angles counter-clockwise and heading differences (φ, β, ε, dh): unchanged; mirrored negated;
- lever arm (starboard, forward), transducer alignment EA, roll: unchanged; mirrored the
  starboard arm, EA and the roll negated, and beams 1 and 2 swapped.

A calibration that is right is therefore **invariant** under a rotation (A and φ unchanged)
and under a mirror A is unchanged and φ changes sign (the mirrored ship's transducer is turned
the other way; the truth's ``phase_deg`` changes sign with it). East ↔ north is the mirror with
θ = −90°.

Positions are integrated from the transformed velocities, from the same start, with the WGS84
metric factors at each step (:func:`adcpkit.core.geodesy.metres_per_degree_wgs84`, the package's
own geodesy) for every transform, the identity included: compare transformed worlds with
``WorldTransform()``, not with the untransformed simulator (whose positions use the CODAS factors,
up to 6·10⁻⁵ apart). The ocean and the gyro error are those of the untransformed world carried
along (the gyro error is not recomputed from the new courses: a gyro's physics knows north, a
calibration must not need to).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from adcpkit.core.geodesy import metres_per_degree_wgs84
from adcpkit.simulate.config import SimConfig
from adcpkit.simulate.gyro import GyroError
from adcpkit.simulate.ocean import Ocean
from adcpkit.simulate.sensors import Ensembles, attitude_ensemble_means, attitude_stream, gps_fixes
from adcpkit.simulate.track import Kinematics, metres_per_degree

__all__ = ["WorldTransform", "transformed_world", "noise_transformed", "positions_from_velocity",
           "gps_fixes_transformed", "attitude_stream_transformed"]


@dataclass(frozen=True)
class WorldTransform:
    """A rotation of the simulated world, optionally after a mirror (module docstring).

    Parameters
    ----------
    rotation_deg : float
        Rotation of every horizontal vector and of the track about its start, degrees
        counter-clockwise (default 0).
    mirror : bool
        Mirror east ↔ west first (default False).
    """

    rotation_deg: float = 0.0
    mirror: bool = False

    @classmethod
    def swap_east_north(cls) -> WorldTransform:
        """East and north swapped: the mirror followed by a rotation of −90°."""
        return cls(rotation_deg=-90.0, mirror=True)

    @property
    def sense(self) -> int:
        """+1, or −1 for a mirror: the factor on angles counter-clockwise and on the starboard
        axis."""
        return -1 if self.mirror else 1

    def vector(self, z):
        """The transformed horizontal vectors `z` (complex east + i north, any units)."""
        z = np.asarray(z)
        if self.mirror:
            z = -np.conj(z)
        return z * np.exp(1j * np.deg2rad(self.rotation_deg))

    def heading(self, h):
        """The transformed compass headings `h`, degrees clockwise from north (unwrapped as
        given)."""
        return self.sense * np.asarray(h, float) - self.rotation_deg

    def angle(self, a):
        """The transformed counter-clockwise angles or heading differences `a`, degrees."""
        return self.sense * np.asarray(a, float)

    @property
    def beams(self) -> np.ndarray:
        """The beam permutation of a 4-beam Janus instrument (beams 1 and 2 are the athwartship
        pair, swapped by a mirror)."""
        return np.array([1, 0, 2, 3] if self.mirror else [0, 1, 2, 3])

    def config(self, cfg: SimConfig) -> SimConfig:
        """`cfg` with the ship's own angles and lever arm transformed (φ, β, the gyro offset,
        heading harmonics are carried by the gyro error itself)."""
        dx, dy = cfg.lever_arm_m
        return cfg.replace(transducer_phase_deg=float(self.angle(cfg.transducer_phase_deg)),
                           antenna_offset_deg=float(self.angle(cfg.antenna_offset_deg)),
                           lever_arm_m=(self.sense * float(dx), float(dy)))

    def attrs(self) -> dict:
        """The transform as netCDF attributes (for the truth)."""
        return {"world_rotation_deg": float(self.rotation_deg), "world_mirror": int(self.mirror)}


def positions_from_velocity(cfg: SimConfig, t: np.ndarray, u_ship: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Longitude and latitude integrated from the ship velocity, from the configured start,
    with the WGS84 metric factors at each step's latitude (two passes, as the track).

    Parameters
    ----------
    cfg : SimConfig
        ``start_lon``, ``start_lat`` (degrees).
    t : numpy.ndarray
        Grid times, s (regular).
    u_ship : numpy.ndarray of complex
        Ship velocity over ground, m/s.

    Returns
    -------
    (lon, lat) : numpy.ndarray
        Degrees east (continuous) and north.
    """
    dt = np.diff(t)
    lat = np.full(t.size, float(cfg.start_lat))
    for _ in range(2):
        _, h_y = metres_per_degree_wgs84(lat)
        lat = cfg.start_lat + np.concatenate([[0.0], np.cumsum(u_ship.imag[1:] * dt / h_y[1:])])
    h_x, _ = metres_per_degree_wgs84(lat)
    lon = cfg.start_lon + np.concatenate([[0.0], np.cumsum(u_ship.real[1:] * dt / h_x[1:])])
    return lon, lat


def transformed_world(world: WorldTransform, cfg: SimConfig, kin: Kinematics, gyro: GyroError,
                      ocean: Ocean) -> tuple[SimConfig, Kinematics, GyroError, Ocean]:
    """The configuration, ship motion, gyro error and ocean of the transformed world.

    Parameters
    ----------
    world : WorldTransform
        The transform.
    cfg, kin, gyro, ocean
        Those of the untransformed world (not modified).

    Returns
    -------
    (SimConfig, Kinematics, GyroError, Ocean)
    """
    u_ship = world.vector(kin.u_ship)
    lon, lat = positions_from_velocity(cfg, kin.t, u_ship)
    events = kin.events.copy()
    if world.mirror:  # a right turn becomes a left turn
        turn = np.abs(events["kind"]) == 2
        events["kind"][turn] = -events["kind"][turn]
    kin2 = dataclasses.replace(kin, u_ship=u_ship, heading=world.heading(kin.heading), lon=lon, lat=lat,
                               events=events)
    parts = {f.name: getattr(gyro, f.name) for f in dataclasses.fields(gyro)}
    gyro2 = GyroError(**{k: (None if v is None else world.angle(v)) for k, v in parts.items()})
    ocean2 = Ocean(reference=world.vector(ocean.reference), shear=world.vector(ocean.shear))
    return world.config(cfg), kin2, gyro2, ocean2


def noise_transformed(world: WorldTransform, measure, noise_free, rng: np.random.Generator):
    """A vector measurement whose additive noise is transformed with the world.

    ``measure(rng)`` and ``noise_free(rng)`` return the same measurement with and without its
    noise (a tuple whose first item is the complex vector, the rest untouched), drawing from
    `rng` in the same order; the noise-free call gets a copy of `rng`. The result is
    ``clean + T(full − clean)``: the signal of the transformed world with the transformed noise
    of the untransformed one.

    Parameters
    ----------
    world : WorldTransform
        The transform.
    measure, noise_free : callable
        ``f(rng) -> (complex array, ...)``.
    rng : numpy.random.Generator
        The sensor's random stream (advanced by `measure` only).

    Returns
    -------
    tuple
        ``measure``'s result with its first item replaced.
    """
    clean = noise_free(copy.deepcopy(rng))
    full = measure(rng)
    z0, zf = clean[0], full[0]
    noise = np.where(np.isfinite(zf) & np.isfinite(z0), zf - z0, 0.0)
    z = np.where(np.isfinite(zf), z0 + world.vector(noise), zf)
    return (z,) + tuple(full[1:])


def gps_fixes_transformed(world: WorldTransform, cfg: SimConfig, kin: Kinematics, stamps: np.ndarray,
                          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """:func:`adcpkit.simulate.sensors.gps_fixes` of the transformed world (`cfg`, `kin`
    already transformed) with its position errors transformed as vectors.

    Returns
    -------
    (lon, lat) : numpy.ndarray
        Degrees.
    """
    clean_cfg = cfg.replace(gps_sigma_m=0.0, gps_outlier_probability=0.0)
    lon0, lat0 = gps_fixes(clean_cfg, kin, stamps, copy.deepcopy(rng))
    lon, lat = gps_fixes(cfg, kin, stamps, rng)
    fx, fy = metres_per_degree(lat0)
    e = world.vector((lon - lon0) * fx + 1j * (lat - lat0) * fy)
    return lon0 + e.real / fx, lat0 + e.imag / fy


def attitude_stream_transformed(world: WorldTransform, cfg: SimConfig, kin: Kinematics, h_gyro: np.ndarray,
                                ens: Ensembles, rng: np.random.Generator) -> dict:
    """:func:`adcpkit.simulate.sensors.attitude_stream` of the transformed world (`cfg`, `kin`,
    `h_gyro` already transformed) with its heading errors (noise, outliers, reacquisition
    offsets) transformed as angles: negated by a mirror."""
    att = attitude_stream(cfg, kin, h_gyro, ens, rng)
    if not world.mirror:
        return att
    ref = np.interp(att["time"], kin.t, kin.heading) + cfg.antenna_offset_deg
    err = (att["heading"] - ref + 180.0) % 360.0 - 180.0
    att = dict(att)
    att["heading"] = (ref - err) % 360.0
    att["ensemble_mean"], att["ensemble_count"] = attitude_ensemble_means(
        cfg, att["time"], att["heading"], att["valid"], ens)
    return att
