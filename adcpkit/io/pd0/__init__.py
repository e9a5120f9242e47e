"""Read Teledyne RD Instruments PD0 ensemble files (VmDas .ENR/.ENS/.ENX/.STA/.LTA, WinRiver II, moorings).

Entry points: :func:`read_pd0` (one profile as a Dataset), :func:`read_pd0_profiles` (every
profile of a dual-profile file), :func:`scan_pd0` (the header walk and its :class:`PD0Report`
without decoding), and the errors :class:`PD0FormatError`, :class:`PD0ProfileError`; the
writer :func:`write_pd0`, :func:`encode_pd0`, :func:`encode_pd0_ensembles` and its error
:class:`PD0EncodeError`.

Modules: :mod:`~adcpkit.io.pd0.scan` (the header walk, checksums, the report),
:mod:`~adcpkit.io.pd0.layouts` (block IDs and byte layouts), :mod:`~adcpkit.io.pd0.decode`
(leaders, profile blocks, bottom track), :mod:`~adcpkit.io.pd0.nmea_blocks` (the VmDas
navigation block and the WinRiver II NMEA blocks), :mod:`~adcpkit.io.pd0.profiles` (which
ensembles form a profile, its Dataset), :mod:`~adcpkit.io.pd0.read` (the readers) and
:mod:`~adcpkit.io.pd0.write` (the writer).

How a file is read
------------------
1. **Header walk** (vectorised). Every ``0x7F7F`` (ensemble) and ``0x7F79`` (TRDI auxiliary
   record) pair of bytes is a candidate; a candidate is valid when its byte count fits in the file
   and the checksum (sum of the ensemble's bytes modulo 65536, stored in the two bytes after it)
   matches. Checksums come from one chunked cumulative sum over the file, not a loop over
   ensembles. Valid ``0x7F7F`` ensembles whose data-type offsets are inconsistent are rejected
   (``bad_header``). Overlaps are resolved in file order. Bytes not covered by a valid record are
   classified: a plausible header whose ensemble does not fit before the next valid record is
   ``truncated``, one that fits but fails its checksum is ``bad_checksum``, anything else is
   ``junk`` (for example an ensemble whose header was zeroed). The scan therefore resynchronises
   at the next valid header and only the damaged ensemble is lost. ``0x7F79`` records are
   counted and skipped.
2. **Block decode** (vectorised). Each data type is decoded for all ensembles at once through
   structured dtypes laid over the file buffer (zero-copy strided views for regularly spaced
   ensembles). Unknown data-type IDs are skipped by their offsets.

Data types decoded: fixed leader ``0x0000``, variable leader ``0x0080``, velocity ``0x0100``,
correlation ``0x0200``, echo intensity ``0x0300``, percent good ``0x0400``, bottom track
``0x0600``, VmDas navigation ``0x2000``, WinRiver II NMEA ``0x2022`` (GGA, VTG, HDT, DBT, binary:
``gga_*``, ``vtg_*``, ``hdt_heading``, ``dbt_depth``) and the WinRiver II raw NMEA text blocks
``0x2101``-``0x2104`` (the same sentences as received: ``nmea_gga_*``, ``nmea_vtg_*``,
``nmea_hdt_heading``, ``nmea_dbt_depth``; damaged sentences skipped).

Clocks
------
``time`` is the instrument's clock from the variable leader: the Y2K real-time clock (bytes
58-65) when the leader has it, else the older two-digit-year RTC (bytes 5-11). The RTC field is
also given as ``rtc_time``. **Neither is UTC in general.** VmDas overwrites the RTC field with the
PC clock, so for VmDas files ``rtc_time`` is the PC time; the navigation block gives the PC clock's
offset from UTC (``nav_pc_clock_offset`` = PC - UTC) and ``time_utc = rtc_time -
nav_pc_clock_offset`` is the UTC time of the ensemble (chosen over the fix times because it
exists even when the fixes are stale). The fix times themselves are ``nav_time_first`` and
``nav_time_last`` (UTC).

Profiles
--------
A profile is a real second ping type, nothing else: the interleaved Ocean Surveyor
narrowband/broadband pings (blocks ``0x0001``, ``0x0081``, ``0x0101``, ... inside one ensemble
form their own profile, as do alternating ensembles of different profiling mode), or a genuine
mid-file reconfiguration. The fields that split are the system configuration word without its
beam-facing bit (frequency, beam pattern and angle, sensor and beam configuration), the beam
count, the beam-angle byte, the profiling mode, the coordinate transform, the bandwidth, and the
cell geometry (cell count, cell size) unless it is *adaptive*: river instruments (Rio Grande,
StreamPro, RiverRay, RiverPro) and any file whose geometry changes at least 10 times among at
least 3 geometries follow the depth with their cells, and are read as one series. Profiles are
numbered 0, 1, ... in order of first appearance; the ``profile_description`` attribute names the
fields that differ, their values, and where the file changes ("cell_size 4.0 m → 8.0 m at
ensemble 1987, byte 1 908 000"). :func:`read_pd0_profiles` returns all of them;
:func:`read_pd0` returns one (the longest, with a warning, when none is asked for).

Per-ensemble fixed-leader fields
--------------------------------
Fields that drift without a change of configuration never split a file; they are variables on
``time``: ``orientation`` ("up"/"down", the beam-facing bit the tilt sensor sets; each ensemble
is transformed with its own), ``cell_size`` and ``bin1_distance`` (m; the bin-1 distance moves
by a centimetre with the sound speed), and, when the cell geometry varies, ``blank`` (m),
``n_cells_used`` and the cell-centre ``distance`` (time, depth_cell), m. With adaptive cells the
file is one series on ``depth_cell`` = the largest cell count; each ensemble's cells sit at
their recorded index, NaN beyond its own count (never re-binned). The ``cell_distance``
coordinate is that of the first ensemble (with adaptive cells, of the first ensemble with the
largest count); ``per_ensemble_fields`` lists the fields that vary.
"""

from adcpkit.io.pd0.read import PD0FormatError, PD0ProfileError, read_pd0, read_pd0_arrays, read_pd0_profiles
from adcpkit.io.pd0.scan import ANOMALY_KINDS as ANOMALY_KINDS  # noqa: F401 - public constant, not in __all__
from adcpkit.io.pd0.scan import PD0Report, scan_pd0
from adcpkit.io.pd0.write import PD0EncodeError, encode_pd0, encode_pd0_ensembles, write_pd0

__all__ = [
    "PD0EncodeError",
    "PD0FormatError",
    "PD0ProfileError",
    "PD0Report",
    "encode_pd0",
    "encode_pd0_ensembles",
    "read_pd0",
    "read_pd0_arrays",
    "read_pd0_profiles",
    "scan_pd0",
    "write_pd0",
]
