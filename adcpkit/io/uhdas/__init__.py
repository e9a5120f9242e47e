"""UHDAS cruise directories: the raw data of the UH data acquisition system, read directly.

Entry points: :func:`open_uhdas` (a cruise directory with the clock of every file, its sensor
streams and ping times), :func:`is_uhdas_dir`, :func:`read_binfile` / :func:`write_binfile`.
:func:`adcpkit.average_pings` takes a cruise directory and averages its pings with these
(``average_pings("cruise_dir", instrument="os75")``); docs/uhdas.md says how and why.

Sources: what UHDAS writes was learnt from the public code of its loggers and of pycurrents, and
this package's own code written from it (nothing copied): the serial loggers
``ExplodingTuna/uhdas_ladcp_terminal`` ``serial_c/`` (``ser_bin.c``, ``ser_asc.c``,
``ser_subs.c``, ``clocks.c``, ``ser_doc.txt``: file names, the ``$UNIXD`` time tags, the
``.raw.log``/``.raw.log.bin`` records, the two PC clocks) and pycurrents
(``gunnarvoet/pycurrents``: ``file/binfile.py`` the binfile format, ``data/nmea/msg.py`` and
``data/nmea/asc2bin.py`` the rbin columns and the time-of-day rules, ``adcp/gbin.py`` the clock
fit, ``adcp/uhdasfile.py`` the directory tree and device names, ``scripts/make_rawlogbin.py``
the text ping index, ``adcp/vmdas.py`` ``FakeUHDAS`` the layout written from VmDas files).

Modules
-------
- :mod:`~adcpkit.io.uhdas.layout`: where the files are, which device gives what;
- :mod:`~adcpkit.io.uhdas.binfile`: the binfile format (``.rbin``, ``.raw.log.bin``);
- :mod:`~adcpkit.io.uhdas.records`: a log's records per message, from rbin or text;
- :mod:`~adcpkit.io.uhdas.clock`: UTC from the monotonic clock (the gbin fit);
- :mod:`~adcpkit.io.uhdas.pingindex`: the per-ping index and its match to the PD0 ensembles;
- :mod:`~adcpkit.io.uhdas.cruise`: the directory opened: clocks, streams, ping times.
"""

from adcpkit.io.uhdas.binfile import Binfile, BinfileError, read_binfile, write_binfile
from adcpkit.io.uhdas.clock import ClockFit, FileClock, fit_monotonic_clock
from adcpkit.io.uhdas.cruise import UhdasCruise, open_uhdas
from adcpkit.io.uhdas.layout import UhdasError, UhdasLayout, is_uhdas_dir, parse_uhdas_name, scan_uhdas
from adcpkit.io.uhdas.records import MESSAGE_COLUMNS

__all__ = ["open_uhdas", "UhdasCruise", "is_uhdas_dir", "scan_uhdas", "UhdasLayout", "UhdasError",
           "parse_uhdas_name", "read_binfile", "write_binfile", "Binfile", "BinfileError", "fit_monotonic_clock",
           "ClockFit", "FileClock", "MESSAGE_COLUMNS"]
