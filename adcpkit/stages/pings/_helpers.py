"""What the modules of :mod:`adcpkit.stages.pings` share: time units, the error, the
configuration check."""

from __future__ import annotations

import numpy as np

from adcpkit.exceptions import AdcpkitError

#: Nanoseconds per second (every time in this package is int64 ns since 1970 UTC).
NS = 1_000_000_000
#: The int64 of ``NaT``: a ping without a valid clock.
NAT = np.iinfo(np.int64).min
#: An "unbounded" time limit, ns.
WIDE = 1 << 62

#: Fixed-leader attributes that must agree between the files averaged together.
CONFIG_KEYS = ("n_cells", "cell_size", "n_beams", "coordinate_system", "frequency", "beam_angle")


class PingAverageError(AdcpkitError):
    """Raw files that cannot be averaged (no ENR file, mixed configurations, no pings left)."""


def check_configuration(attrs: dict, ref_attrs: dict, name) -> None:
    """Raise :class:`PingAverageError` when the file `name` (fixed-leader `attrs`) differs from
    the first file (`ref_attrs`) in any of :data:`CONFIG_KEYS`."""
    diff = [k for k in CONFIG_KEYS if attrs.get(k) != ref_attrs.get(k)]
    if diff:
        raise PingAverageError(
            f"{name} differs from {ref_attrs.get('source_file')} in "
            + ", ".join(f"{k} ({attrs.get(k)!r} vs {ref_attrs.get(k)!r})" for k in diff)
            + "; average files of one configuration together")


def gap_warn_ns(gap_warn_s: float | None, ping_dt: int) -> float:
    """The time gap between pings that gives a warning, ns: `gap_warn_s` (s), default the larger
    of 60 s and 10 ping intervals (`ping_dt`, ns)."""
    return (gap_warn_s if gap_warn_s is not None else max(60.0, 10.0 * ping_dt / 1e9)) * NS
