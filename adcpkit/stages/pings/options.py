"""The options of one :func:`average_pings` run, in one object that travels to every chunk (and
to the dask workers)."""

from __future__ import annotations

from dataclasses import dataclass, field

from adcpkit.stages.pings._helpers import NS
from adcpkit.stages.pings.attitude import HeadingOptions
from adcpkit.stages.pings.editing import PingEditOptions

__all__ = ["AverageOptions"]


@dataclass(frozen=True)
class AverageOptions:
    """Everything :func:`average_pings` was asked, but the files.

    Parameters
    ----------
    ensemble_seconds : float
        Ensemble length, s (300; boundaries at multiples of it since 00:00 UTC).
    stream_seconds : float
        Decimation of the kept attitude and fix streams, s (10; 0 keeps every sample).
    heading : HeadingOptions
        The per-ping heading (gyro source, attitude despike and interpolation, heading stage).
    edit : PingEditOptions
        The single-ping editing thresholds.
    ping : {"nb", "bb"} or None
        Profile of dual-profile Ocean Surveyor files.
    alignment : float or None
        Transducer alignment EA, degrees clockwise from the bow to beam 3 (None: the file's).
    use_tilts : bool
        Use each ping's pitch and roll in the rotation (True).
    pc_clock_offset : float or None
        PC clock minus UTC, s, where neither a navigation block nor a ``$PADCP`` tag gives it.
    max_fix_gap_s : float
        Longest fix gap across which positions are interpolated, s (360).
    gap_warn_s : float or None
        Time gap between pings that gives a warning, s (None: max(60, 10 ping intervals)).
    chunk_pings : int
        Pings per processing batch, pings (20000).
    ping_dt : int
        Ping interval, ns (the median PC-clock interval of the first file that has one; 0:
        unknown).
    log_workers : int
        Processes reading the logs ahead of the pings in each chunk, processes (1: none).
    transducer_depth : float or None
        Transducer depth, m (None: median of the variable leaders').
    cruise_id : str or None
        Cruise name (None: the first ENR file's stem).
    instrument : str or None
        Sonar name as CODAS spells it (None: from the fixed leader).
    source_attrs : tuple of (str, object)
        Attributes of the input's acquisition system put on the Dataset (UHDAS: the devices,
        the clock fit; they override the VmDas defaults such as ``source_program``).
    """

    ensemble_seconds: float = 300.0
    stream_seconds: float = 10.0
    heading: HeadingOptions = field(default_factory=HeadingOptions)
    edit: PingEditOptions = field(default_factory=PingEditOptions)
    ping: str | None = None
    alignment: float | None = None
    use_tilts: bool = True
    pc_clock_offset: float | None = None
    max_fix_gap_s: float = 360.0
    gap_warn_s: float | None = None
    chunk_pings: int = 20000
    ping_dt: int = 0
    log_workers: int = 1
    transducer_depth: float | None = None
    cruise_id: str | None = None
    instrument: str | None = None
    source_attrs: tuple = ()

    @property
    def ensemble_ns(self) -> int:
        """Ensemble length, ns."""
        return int(round(float(self.ensemble_seconds) * NS))

    @property
    def stream_ns(self) -> int:
        """Decimation of the kept streams, ns (0: none)."""
        return int(round(float(self.stream_seconds) * NS))
