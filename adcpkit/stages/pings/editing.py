"""Single-ping editing: the tests, their CODAS/UHDAS defaults and the per-ping, per-bin flags.

Every ping-bin gets a code: 0 accepted, else 1 + the index in :data:`EDIT_TESTS` of the first
test it fails. The tests of one ping are here (:func:`edit_codes`); the tests that need the
ensemble's pings run on each complete ensemble: the amplitude tests (UHDAS ``ampfilt``, the
bottom found in the echo amplitude, the UHDAS weak-profile test, the CODAS wire test) in
:mod:`adcpkit.stages.pings.amplitude`, then the spike test in
:func:`adcpkit.stages.pings.accumulate.flag_spikes`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from adcpkit.io.vmdas import instrument_name

__all__ = ["EDIT_TESTS", "EDIT_DEFAULTS", "edit_defaults", "PingEditOptions", "edit_code", "edit_codes",
           "beam_min"]

#: Names of the ping-editing tests, in the order they are applied; a rejected value is counted
#: under the first test it fails.
EDIT_TESTS = ("bad_value", "correlation", "percent_good", "error_velocity", "sidelobe",
              "top_bins", "weak_profile", "amplitude", "bottom", "wire", "spike")

#: CODAS/UHDAS-style single-ping editing defaults (units in :func:`average_pings`).
#: ``correlation_min``, ``error_velocity_max`` and ``weak_profile_percent`` depend on the
#: instrument family as in UHDAS (pycurrents ``adcp_specs.ping_editparams``): Ocean Surveyor
#: 120 counts, 0.8 m/s and 30 %; BroadBand 70 counts, 0.8 m/s and 30 %; Workhorse (and any
#: other family, as a Sentinel V) 70 counts, 0.5 m/s and 50 %; narrowband 0.5 m/s and 30 % with
#: no correlation test (its pings carry no correlation).
EDIT_DEFAULTS = {
    "correlation_min": {"os": 120.0, "wh": 70.0, "bb": 70.0, "nb": 0.0},
    "pg_min": 30.0,
    "error_velocity_max": {"os": 0.8, "wh": 0.5, "bb": 0.8, "nb": 0.5},
    "sidelobe": True,
    "top_bins": 1,
    "weak_profile_percent": {"os": 30.0, "wh": 50.0, "bb": 30.0, "nb": 30.0},
    "reference_bins": (2, 20),
    "spike_max": 1.0,
    "bt_error_velocity_max": 0.5,
    "weak_profile_method": "reference",
    "amplitude_spike_max": 40.0,
    "bottom_bump_min": 55.0,
    "wire_error_velocity_max": 0.0,
}


#: The thresholds whose default depends on the instrument family (None until resolved).
_FAMILY_DEFAULTS = ("correlation_min", "error_velocity_max", "weak_profile_percent")


def _family(attrs: dict) -> str:
    name = instrument_name(attrs)
    for fam in ("os", "wh", "bb", "nb"):
        if name.startswith(fam):
            return fam
    return "wh"


def edit_defaults(attrs: dict) -> dict:
    """The editing defaults for the instrument described by PD0 fixed-leader `attrs`.

    Parameters
    ----------
    attrs : dict
        Attributes of a :func:`adcpkit.io.read_pd0` Dataset (instrument family, frequency).

    Returns
    -------
    dict
        :data:`EDIT_DEFAULTS` with the family-dependent values resolved (counts, m/s).
    """
    fam = _family(attrs)
    out = dict(EDIT_DEFAULTS)
    out["correlation_min"] = EDIT_DEFAULTS["correlation_min"][fam]
    out["error_velocity_max"] = EDIT_DEFAULTS["error_velocity_max"][fam]
    out["weak_profile_percent"] = EDIT_DEFAULTS["weak_profile_percent"][fam]
    return out


@dataclass(frozen=True)
class PingEditOptions:
    """The thresholds of the single-ping editing (the keywords of :func:`average_pings`).

    Parameters
    ----------
    correlation_min : float or None
        Lowest correlation of any beam, counts (None: by instrument family,
        :data:`EDIT_DEFAULTS`; 0 disables).
    pg_min : float
        Lowest percent good (beam coordinates: of any beam), percent (30; 0 disables).
    error_velocity_max : float or None
        Largest absolute error velocity, m/s (None: by instrument family).
    sidelobe : bool
        Reject bins reaching below ``cos(beam angle)`` times the ping's shallowest BT range
        (True).
    top_bins : int
        Bins next to the transducer rejected (ringing), bins (1).
    weak_profile_percent : float or None
        Reject a whole ping with fewer good bins than this in the reference layer, percent
        (None: by instrument family, 30 or 50 for a Workhorse).
    reference_bins : (int, int)
        1-based first and last bin of the reference layer of the weak-profile and spike tests,
        bins (2, 20).
    spike_max : float
        Largest deviation of a bin from its ping's reference-layer mean, beyond the ensemble
        median of that deviation, m/s (1.0).
    bt_error_velocity_max : float
        Largest absolute bottom-track error velocity, m/s (0.5).
    weak_profile_method : {"reference", "uhdas"}
        "reference" (default): the weak-profile test of each ping on the reference layer (above);
        "uhdas": UHDAS's test per ensemble (pycurrents ``pingavg.weak_profile_edit``): a ping is
        weak with fewer good bins than `weak_profile_percent` of the bins down to the median last
        good bin above the bottom found in the amplitude, else down to the 90th percentile of
        the pings' good-bin counts (good: not failing bad value, correlation, percent good,
        error velocity or amplitude).
    amplitude_spike_max : float
        UHDAS ``ampfilt``: reject a bin (and the bins above and below it) where the echo
        amplitude of a beam exceeds the mean of the neighbouring pings' by more than this,
        counts (40; 0 disables).
    bottom_bump_min : float
        UHDAS ``bigtarget_ampthresh``: the bottom is the largest amplitude (spreading-loss
        compensated) among the bins whose bump coefficient (regression on a Blackman window
        widening with range) reaches this, counts (55; 0 disables); bins beyond
        ``cos(beam angle)`` times its range, less a quarter of a cell plus pulse, are rejected.
    bottom_median_pings : int
        UHDAS ``bigtarget_mab_window``: running-median window over the ensemble's pings of each
        beam's bottom bin, pings (11).
    wire_error_velocity_max : float
        CODAS ``wire_ecutoff``: on station, reject the bins (and their neighbours above and
        below) of an ensemble whose mean error velocity reaches this in bins 1 to `wire_bins`
        (a CTD wire in a beam), m/s (0: disabled, as CODAS starts it; its value is 0.12).
    wire_bins : int
        CODAS ``wire_lastbin``: the bins tested for the wire, bins (20).
    wire_speed_max : float
        Ship speed over ground below which an ensemble is on station for the wire test, m/s
        (1.0).
    """

    correlation_min: float | None = None
    pg_min: float = EDIT_DEFAULTS["pg_min"]
    error_velocity_max: float | None = None
    sidelobe: bool = EDIT_DEFAULTS["sidelobe"]
    top_bins: int = EDIT_DEFAULTS["top_bins"]
    weak_profile_percent: float | None = None
    reference_bins: tuple[int, int] = EDIT_DEFAULTS["reference_bins"]
    spike_max: float = EDIT_DEFAULTS["spike_max"]
    bt_error_velocity_max: float = EDIT_DEFAULTS["bt_error_velocity_max"]
    weak_profile_method: str = EDIT_DEFAULTS["weak_profile_method"]
    amplitude_spike_max: float = EDIT_DEFAULTS["amplitude_spike_max"]
    bottom_bump_min: float = EDIT_DEFAULTS["bottom_bump_min"]
    bottom_median_pings: int = 11
    wire_error_velocity_max: float = EDIT_DEFAULTS["wire_error_velocity_max"]
    wire_bins: int = 20
    wire_speed_max: float = 1.0

    def __post_init__(self):
        # each threshold in its type (None: the family default of the three that have one)
        for name, typ in (("correlation_min", float), ("pg_min", float), ("error_velocity_max", float),
                          ("sidelobe", bool), ("top_bins", int), ("weak_profile_percent", float),
                          ("spike_max", float), ("bt_error_velocity_max", float),
                          ("amplitude_spike_max", float), ("bottom_bump_min", float), ("bottom_median_pings", int),
                          ("wire_error_velocity_max", float), ("wire_bins", int), ("wire_speed_max", float)):
            v = getattr(self, name)
            if v is not None or name not in _FAMILY_DEFAULTS:
                object.__setattr__(self, name, typ(v))
        object.__setattr__(self, "reference_bins", tuple(int(x) for x in self.reference_bins))
        if self.weak_profile_method not in ("reference", "uhdas"):
            raise ValueError(f"weak_profile_method must be 'reference' or 'uhdas'; found {self.weak_profile_method!r}")

    def resolved(self, attrs: dict) -> PingEditOptions:
        """These options with the family defaults (:func:`edit_defaults`) of the instrument of
        fixed-leader `attrs` where a threshold is None."""
        family = edit_defaults(attrs)
        return replace(self, **{name: family[name] for name in _FAMILY_DEFAULTS if getattr(self, name) is None})

    def to_attrs(self) -> dict:
        """The thresholds as netCDF attributes ``ping_edit_<name>`` (tuples as lists, booleans as
        0/1)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f"ping_edit_{f.name}"] = list(v) if isinstance(v, tuple) else (int(v) if isinstance(v, bool) else v)
        return out


def edit_code(name: str) -> int:
    """The code of the ping-bins that fail the test `name` first: 1 + its index in
    :data:`EDIT_TESTS`."""
    return 1 + EDIT_TESTS.index(name)


def beam_min(x: np.ndarray) -> np.ndarray:
    """Minimum over the last (beam) axis, elementwise (much faster than .min(axis=-1) for 4 beams)."""
    out = x[..., 0]
    for k in range(1, x.shape[-1]):
        out = np.minimum(out, x[..., k])
    return out


def edit_codes(vel: np.ndarray, earth: np.ndarray, correlation, percent_good, bt_range_min, attrs: dict,
               cell_distance: np.ndarray, edit: PingEditOptions) -> np.ndarray:
    """The edit code of every ping-bin from the tests of single pings (:data:`EDIT_TESTS` up to
    ``weak_profile``; the others need the ensemble's pings).

    Parameters
    ----------
    vel : numpy.ndarray
        Recorded velocities (n, nc, 4), m/s, in the file's coordinates.
    earth : numpy.ndarray
        The same in earth coordinates (east, north, up, error), m/s.
    correlation, percent_good : numpy.ndarray or None
        Correlation (counts) and percent good (percent) per beam, (n, nc, 4).
    bt_range_min : numpy.ndarray or None
        Shallowest bottom-track beam range of each ping, m (None: no side-lobe test).
    attrs : dict
        Fixed-leader attributes of the file (coordinate system, beam angle, cell size).
    cell_distance : numpy.ndarray
        Distance of each bin centre from the transducer, m.
    edit : PingEditOptions
        The thresholds, family defaults resolved.

    Returns
    -------
    numpy.ndarray of int8
        (n, nc): 0 accepted, else the :func:`edit_code` of the first failing test.
    """
    cs = attrs["coordinate_system"]
    n, nc = vel.shape[:2]
    code = np.zeros((n, nc), np.int8)

    def flag(mask, name):
        np.copyto(code, np.int8(edit_code(name)), where=(code == 0) & mask)

    # the tests in order; the first failing one gives the code, so the masks are applied from
    # the last to the first, each overwriting the later ones (no "not failed yet" mask per test)
    tests = [(~np.isfinite(vel[..., 0] + vel[..., 1] + vel[..., 2] + vel[..., 3] + earth[..., 0] + earth[..., 1]),
              "bad_value")]
    if correlation is not None and edit.correlation_min > 0:
        tests.append((beam_min(correlation) < edit.correlation_min, "correlation"))
    if percent_good is not None and edit.pg_min > 0:
        pgv = (beam_min(percent_good) if cs == "beam"
               else percent_good[..., 0].astype(np.int16) + percent_good[..., 3])
        tests.append((pgv < edit.pg_min, "percent_good"))
    with np.errstate(invalid="ignore"):
        tests.append((np.abs(earth[..., 3]) > edit.error_velocity_max, "error_velocity"))
    if bt_range_min is not None and edit.sidelobe:
        cut = bt_range_min * np.cos(np.deg2rad(float(attrs.get("beam_angle", 20.0))))
        reach = cell_distance + 0.5 * float(attrs.get("cell_size", 0.0))
        tests.append((np.isfinite(cut)[:, None] & (reach[None, :] > cut[:, None]), "sidelobe"))
    if edit.top_bins > 0:
        top = np.zeros(nc, bool)
        top[:int(edit.top_bins)] = True
        tests.append((np.broadcast_to(top, (n, nc)), "top_bins"))
    for mask, name in reversed(tests):
        np.copyto(code, np.int8(edit_code(name)), where=mask)
    del tests
    if edit.weak_profile_method != "reference":
        return code  # the UHDAS weak-profile test runs per ensemble (adcpkit.stages.pings.amplitude)
    # weak profile: too few good bins in the reference layer
    r0, r1 = edit.reference_bins
    ref = slice(r0 - 1, min(r1, nc))
    good_ref = (code[:, ref] == 0).sum(axis=1)
    nref = max(ref.stop - ref.start, 1)
    weak = 100.0 * good_ref / nref < edit.weak_profile_percent
    flag(weak[:, None] & np.ones((1, nc), bool), "weak_profile")
    return code
