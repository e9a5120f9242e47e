"""Read NMEA 0183 logs (plain, VmDas N1R/N2R, UHDAS time-tagged) into one Dataset per sentence family.

Entry points: :func:`read_nmea`, :data:`FAMILIES`, and the error :class:`NMEAChecksumError`.

Modules: :mod:`~adcpkit.io.nmea.read` (the reader: chunks, counts, dating, the Datasets),
:mod:`~adcpkit.io.nmea.chunks` (one chunk, vectorised: lines, families, checksums),
:mod:`~adcpkit.io.nmea.fields` (field text to columns), :mod:`~adcpkit.io.nmea.layouts` (the
columns of lines that share a layout, at fixed byte positions), :mod:`~adcpkit.io.nmea.sentences` (the
families and their decoders) and :mod:`~adcpkit.io.nmea.streams` (fixes, gyro, attitude and
``$PADCP`` streams of the logs of a cruise, as plain arrays).

Families (keys of the returned dict; any talker ID is accepted for the standard sentences):

========== ================================================================================
GGA        fix: time, lat, lon, quality, satellites, hdop, altitude, geoid separation, age
RMC        fix: time (with date), status, lat, lon, speed and course over ground
VTG        course (true, magnetic) and speed over ground
ZDA        time with date, local zone
HDT        true heading (gyro)
HDG        magnetic-sensor heading, deviation, variation
ATT        Ashtech ``$PASHR,ATT``: GPS seconds of week, heading, pitch, roll, mrms, brms, reset
PAT        Ashtech ``$PASHR,PAT`` / ``$GPPAT``: time, position, heading, pitch, roll, mrms,
           brms, reacquisition flag
POSMV      POS MV ``$PASHR,hhmmss.sss,...``: heading, roll, pitch, heave, their accuracies,
           aiding (GPS quality) flag, GAMS/IMU status flag
PSXN20     Seapath ``$PSXN,20``: quality flags of position, height, heading, roll/pitch
PSXN23     Seapath ``$PSXN,23``: roll, pitch, heading, heave
PADCP      VmDas N1R/N2R ensemble tags ``$PADCP,ens,yyyymmdd,hhmmss.ss,offset``: ensemble
           number, PC time, PC clock offset from UTC (s, PC - UTC) and the UTC time they imply
========== ================================================================================

Each Dataset has dim ``record`` (one per accepted sentence, in file order) with coordinate
``line`` (1-based line number in the file). Times are ``datetime64[ns]`` UTC. Sentences that
carry only a time of day (GGA, PAT, POSMV) get their date from the nearest preceding
date-bearing sentence (ZDA or RMC; else UHDAS unix-time tags; else VmDas ``$PADCP`` UTC; else
the `date` argument) and are moved across midnight to within 12 h of it, so a log that runs
through midnight is dated correctly. ATT gives GPS seconds of week only (no date is implied).

Time tags: UHDAS-style logs put ``$UNIXD,<t>,...`` on the line before each sentence, or a
leading number before the ``$`` on the same line; ``<t>`` larger than 1e8 is unix time (s),
smaller is a CODAS decimal day (needs `yearbase`). Every family then gets ``tag_time``
(or ``tag_dday`` when no `yearbase` is given). In N1R/N2R files every family gets
``adcp_ensemble``, the ensemble number of the preceding ``$PADCP`` line (-1 before the first).

Checksums (``*hh``: exactly two hex digits, either case) are verified; lines with a bad
checksum are dropped and counted (``checksum="drop"``), kept with ``checksum_ok`` False
(``"keep"``), or raise :class:`NMEAChecksumError` (``"raise"``). NMEA 0183 makes the checksum
optional, so the rule for lines without one is per log and family: where most of a family's
lines in the log carry a checksum (VmDas and UHDAS logs always do), a line without one has been
cut or joined to the next, and counts as a bad checksum (``n_missing_checksum`` of them); where
they do not (VmDas ``$PADCP`` tags), lines without one are accepted. Lines that cannot be parsed
(control, NUL or non-ASCII bytes, fewer than their family's standard number of fields, a line
cut after its sentence ID) and sentences that fail their field checks (a position without its
hemisphere; text in a numeric field; a time, date, position, heading, pitch, roll or flag out
of range: see :mod:`~adcpkit.io.nmea.sentences`) are dropped and counted as malformed; empty
fields are NaN. The
dropped lines' numbers are listed (the first 1000) in the ``dropped_lines`` attribute of their
family, lines of no known family in ``unrecognised_lines``. CR LF, LF and a lone CR all end a
line. No content makes the reader raise: only a missing file (``FileNotFoundError``), a bad
argument (``ValueError``) or ``checksum="raise"`` (:class:`NMEAChecksumError`) do.

The reader is vectorised: the file is read in chunks of bytes, lines and fields are located
with numpy, checksums are XOR-reduced with ``np.bitwise_xor.reduceat``, and each family's
field text is handed to pandas' C CSV parser in one call per chunk. Its fast path (the
default) keeps CR LF line ends in place when the chunk has no lone CR, reads the sentence ID
window through a strided view, reads the fields of the lines that share a layout (length and
comma, point and sign positions: what a logger writes) at fixed byte positions, digits to
numbers by one exact product and one division per field (:mod:`~adcpkit.io.nmea.layouts`), and
hands any other lines' field text, gathered with 32-bit indices, to pandas' ``TextReader`` for
only the columns the family decoders use; the reference path
(``adcpkit.io.nmea.read._FAST = False``, what the reader did before) rewrites line ends, gathers with 64-bit
indices and converts every column through ``pandas.read_csv``. The two give identical results
(values, dtypes, counts, line numbers; tests/test_io_nmea.py checks it on real and damaged
logs); benchmarks/bench_nmea.py times both.
"""

from adcpkit.io.nmea.read import NMEAChecksumError, read_nmea
from adcpkit.io.nmea.sentences import FAMILIES

__all__ = ["FAMILIES", "NMEAChecksumError", "read_nmea"]
