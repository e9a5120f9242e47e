"""The UHDAS input of :func:`~adcpkit.stages.pings.average_pings`: a cruise directory's ``.raw``
files and sensor logs, as the plan's PD0 files and logs.

A UHDAS cruise directory (:mod:`adcpkit.io.uhdas`) is opened once (its layout and the clock of
every file base); then each ``.raw`` file stands in for an ENR file (:class:`UhdasPingFile`: its
span from the ping index, its pings with their UTC from the clock fit) and each file base's
sensor logs for an N1R/N2R pair (:class:`UhdasLogs`: the position, gyro and attitude streams of
that base), so that the chunks, the log window, the per-ping heading, the editing and the
averaging are those of the VmDas path, streamed file by file in the same bounded memory. The
PC−UTC offset of each ping is its PC realtime clock minus its fitted UTC (recorded, not used:
UTC comes from the fit). Pings of a segment without GPS fixes have no UTC and are dropped
(counted as pings without a valid clock), never timed by the PC clock.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from adcpkit.io.uhdas import open_uhdas
from adcpkit.io.uhdas.clock import FileClock
from adcpkit.io.uhdas.cruise import base_records, streams_from_records
from adcpkit.io.uhdas.layout import UhdasLayout
from adcpkit.io.uhdas.pingindex import ensemble_numbers_at, match_ensembles, read_ping_index
from adcpkit.stages.pings._helpers import NAT, WIDE
from adcpkit.stages.pings.plan import LogSpan, PD0Span
from adcpkit.stages.pings.reading import FilePings, read_file_pings

__all__ = ["UhdasPingFile", "UhdasLogs", "UhdasInputs", "uhdas_inputs"]

_OFFSET_SOURCE = "UHDAS clock: monotonic clock fitted to GPS UTC per segment of files"


def _index_times(index: Path, clock: FileClock) -> tuple[dict, np.ndarray, np.ndarray]:
    idx = read_ping_index(index)
    c = idx.columns
    utc = clock.ns_from_monotonic(c["monotonic_dday"])
    pc = clock.ns_from_dday(c["unix_dday"])
    return c, utc, pc


@dataclass(frozen=True)
class UhdasPingFile:
    """A UHDAS ``.raw`` file where :func:`average_pings` expects an ENR file (it answers
    ``stat()``, ``name``, ``stem`` and ``str()`` as a path does).

    Attributes
    ----------
    path : pathlib.Path
        The ``.raw`` (or ``.raw.gz``) file.
    index : pathlib.Path
        Its ping index (``.raw.log.bin`` or ``.raw.log``).
    base : str
        The file base.
    clock : FileClock
        The base's clock.
    """

    path: Path
    index: Path
    base: str
    clock: FileClock

    def __str__(self) -> str:
        return str(self.path)

    def __fspath__(self) -> str:
        return str(self.path)

    @property
    def name(self) -> str:
        """The file name."""
        return self.path.name

    @property
    def stem(self) -> str:
        """The file base."""
        return self.base

    def stat(self):
        """The ``.raw`` file's ``os.stat`` result."""
        return self.path.stat()

    def span(self) -> PD0Span:
        """Where the file lies: fitted UTC of its first and last pings (ns), their ensemble
        numbers and the median ping interval of its first 64 pings (ns)."""
        c, utc, _ = _index_times(self.index, self.clock)
        good = utc != NAT
        if not good.any():
            return PD0Span(self, WIDE, WIDE, 0, 0, 0)
        t, en = utc[good], c["pingnum"][good]
        dt = int(np.median(np.diff(t[:64]))) if t.size > 1 else 0
        return PD0Span(self, int(t.min()), int(t.max()), int(en[0]), int(en[-1]), max(dt, 0))

    def read_pings(self, ping: str | None) -> FilePings:
        """The file's pings (:func:`~adcpkit.stages.pings.reading.read_file_pings`) matched to
        their index records, with the PC clock and the PC−UTC offset of the clock fit; decoded
        ensembles without a record are dropped and counted as damaged."""
        if self.path.suffix.lower() == ".gz":
            with tempfile.TemporaryDirectory(prefix="adcpkit_uhdas_") as tmp:
                plain = Path(tmp) / self.path.with_suffix("").name
                with gzip.open(self.path, "rb") as src, open(plain, "wb") as dst:
                    shutil.copyfileobj(src, dst)
                fp = read_file_pings(plain, ping)
                raw = np.fromfile(plain, np.uint8)
        else:
            fp = read_file_pings(self.path, ping)
            raw = np.fromfile(self.path, np.uint8)
        c, utc, pc = _index_times(self.index, self.clock)
        rows = ensemble_numbers_at(raw, c["offset"], c["n_bytes"])
        del raw
        j = match_ensembles(fp.ensemble_number, rows)
        keep = j >= 0
        jj = j[keep]
        u, p = utc[jj], pc[jj]
        p = np.where(u == NAT, NAT, p)  # no fit: no time (dropped as pings without a clock)
        # the offset is recorded, not used; pings without a time (NaT) need none
        offset = np.where((u != NAT) & (p != NAT), (p - u) / 1e9, 0.0)
        return replace(fp, path=self.path, arrays=fp.arrays.take(keep), pc=p,
                       ensemble_number=fp.ensemble_number[keep], nav_offset=offset, nav_fixes=None,
                       n_bad=fp.n_bad + int((~keep).sum()), offset_source=_OFFSET_SOURCE)


@dataclass(frozen=True)
class UhdasLogs:
    """The sensor logs of one UHDAS file base where :func:`average_pings` expects an NMEA log
    (``read_streams()`` gives its streams).

    Attributes
    ----------
    layout : UhdasLayout
        The directory, reduced to this base.
    base : str
        The file base.
    clock : FileClock
        The base's clock.
    """

    layout: UhdasLayout
    base: str
    clock: FileClock

    def __str__(self) -> str:
        return f"{self.layout.root / 'raw'}/*/{self.base}.*"

    def _files(self) -> list[Path]:
        return [p for role, dm in self.layout.devices.items() if dm is not None
                for _, p in self.layout.sources(dm[0], dm[1], self.base)]

    def stat(self):
        """An ``os.stat``-like result whose ``st_size`` is the size of the base's logs used."""
        return SimpleNamespace(st_size=sum(p.stat().st_size for p in set(self._files())))

    def read_streams(self) -> tuple[dict, int]:
        """The base's position, gyro and attitude streams and its damaged lines and records."""
        wanted = {r: dm for r, dm in self.layout.devices.items() if dm is not None}
        recs, bad, _ = base_records(self.layout, self.base, wanted)
        return streams_from_records(recs, self.clock), bad


@dataclass
class UhdasInputs:
    """A UHDAS cruise directory prepared for :func:`average_pings`.

    Attributes
    ----------
    files : list of UhdasPingFile
        The ``.raw`` files, in time order.
    logs : list of UhdasLogs
        The sensor logs of each base.
    spans : list of LogSpan
        Where each base's logs lie (UTC).
    attrs : tuple of (str, object)
        The attributes of the input for the Dataset.
    cruise_id : str
        The cruise directory's name.
    """

    files: list
    logs: list
    spans: list
    attrs: tuple
    cruise_id: str


def _log_kinds(layout: UhdasLayout) -> str:
    kinds = set()
    for role, dm in layout.devices.items():
        if dm is None:
            continue
        for b in layout.bases:
            src = layout.sources(dm[0], dm[1], b)
            if src:
                kinds.add(src[0][0])
    return " and ".join(sorted(kinds)) or "none"


def uhdas_inputs(root: str | os.PathLike, instrument: str | None = None, devices: dict | None = None) -> UhdasInputs:
    """Open a UHDAS cruise directory for :func:`average_pings`.

    Parameters
    ----------
    root : str or path-like
        The cruise directory.
    instrument : str, optional
        The ADCP's ``raw/`` folder (``"os75"``; default: the only one).
    devices : dict, optional
        Role -> device (:func:`adcpkit.io.uhdas.scan_uhdas`).

    Returns
    -------
    UhdasInputs

    Raises
    ------
    adcpkit.io.uhdas.UhdasError
        Not a usable cruise directory, or a device choice it cannot meet.
    """
    cruise = open_uhdas(root, instrument, devices)
    lay = cruise.layout
    files, logs, spans = [], [], []
    pc_minus_utc = []
    for b in lay.bases:
        clk = cruise.clocks[b]
        files.append(UhdasPingFile(lay.raw[b], lay.index[b], b, clk))
        sub = replace(lay, bases=[b], raw={b: lay.raw[b]}, index={b: lay.index[b]}, names={b: lay.names[b]},
                      notes=[])
        g = UhdasLogs(sub, b, clk)
        logs.append(g)
        t0, t1 = cruise.span_ns(b)
        spans.append(LogSpan(g, t0, t1, None, None))
        _, utc, pc = _index_times(lay.index[b], clk)
        ok = (utc != NAT) & (pc != NAT)
        if ok.any():
            d = (pc[ok] - utc[ok]) / 1e9
            pc_minus_utc.append((float(d.min()), float(d.max())))
    fits = {id(c.fit): c.fit for c in cruise.clocks.values()}.values()
    resid = [f.resid_s for f in fits if f.method == "line"]
    dev = {role: (f"{dm[0]}:{dm[1]}" if dm else "none") for role, dm in lay.devices.items()}
    attrs = {
        "source_program": "UHDAS (single pings)",
        "uhdas_cruise_dir": str(lay.root),
        "uhdas_instrument": lay.instrument,
        "uhdas_position_device": dev["position"],
        "uhdas_heading_device": dev["heading"],
        "uhdas_attitude_device": dev["attitude"],
        "uhdas_log_source": _log_kinds(lay),
        "uhdas_clock": "ping UTC = p0 + (1 + p1) * monotonic_dday, fitted per segment of at most 6 files "
                       "to the running maximum (61 fixes) of GPS UTC - monotonic (pycurrents gbin.py)",
        "uhdas_clock_segments": int(max(c.segment for c in cruise.clocks.values()) + 1),
        "uhdas_clock_pieces": len(list(fits)),
        "uhdas_clock_fit_resid_max_s": float(max(resid)) if resid else float("nan"),
        "uhdas_pc_minus_utc_min_s": min(a for a, _ in pc_minus_utc) if pc_minus_utc else float("nan"),
        "uhdas_pc_minus_utc_max_s": max(b for _, b in pc_minus_utc) if pc_minus_utc else float("nan"),
        "uhdas_notes": "; ".join(cruise.notes) or "none",
    }
    return UhdasInputs(files, logs, spans, tuple(attrs.items()), lay.root.resolve().name)
