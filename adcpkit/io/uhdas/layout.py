"""Where things are in a UHDAS cruise directory: the instruments, the serial devices and their
messages, the file bases, and which file of each device holds a base (rbin or text log).

The layout (pycurrents ``pycurrents/adcp/uhdasfile.py`` ``UHDAS_Tree``; the loggers' file names
from ``serial_c/ser_subs.c`` ``get_fp``)::

    CRUISE_DIR/
        raw/<instrument>/<prefix><yyyy>_<ddd>_<sssss>.raw            PD0 ensembles as sent
        raw/<instrument>/<prefix><yyyy>_<ddd>_<sssss>.raw.log.bin    per-ping index (binfile)
        raw/<instrument>/<prefix><yyyy>_<ddd>_<sssss>.raw.log        the same as text
        raw/<device>/<prefix><yyyy>_<ddd>_<sssss>.<ext>               time-tagged serial text
        rbin/<device>/<prefix><yyyy>_<ddd>_<sssss>.<msg>.rbin         the messages as binfiles

``ddd`` is the zero-based day of the year and ``sssss`` the second of the day of the PC clock
when the file was opened (UHDAS file-name method 1; method 0 writes the day fraction × 1e5, read
the same way: only the order of the names matters here). Every stream's files are named from
one start time and cut every 2 h, so one *base* (``<prefix><yyyy>_<ddd>_<sssss>``) names the
same time span in every device. Not read: ``proc/`` (CODAS processing), ``gbin/`` (gridded
products made from ``rbin``), CODAS databases, ``raw/log`` and the ``*.err`` logs.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adcpkit.exceptions import AdcpkitError
from adcpkit.io.inputs import looks_like_uhdas_dir
from adcpkit.io.uhdas.records import MESSAGE_COLUMNS, messages_in_text

__all__ = ["UhdasError", "UhdasName", "parse_uhdas_name", "is_uhdas_dir", "uhdas_instruments", "UhdasLayout",
           "scan_uhdas", "ROLES", "ATTITUDE_MESSAGES"]

#: The roles a device plays: positions (GGA ``gps``), gyro heading (HDT ``hdg``), GPS attitude.
ROLES = ("position", "heading", "attitude")
#: Attitude messages, in order of preference for the default choice.
ATTITUDE_MESSAGES = ("pmv", "sea", "paq", "pat", "adu")
_ROLE_MESSAGES = {"position": ("gps",), "heading": ("hdg",), "attitude": ATTITUDE_MESSAGES}
# default device names, in order of preference (UHDAS config names; uhdasfile.headingmsg)
_PREFERRED = {"position": ("gpsnav", "gps", "posmv", "seapath", "ashtech"),
              "heading": ("gyro",),
              "attitude": ("posmv", "seapath", "ashtech", "adu", "ashpaq")}
_ATTITUDE_DEVICES = ("posmv", "seapath", "ashtech", "adu", "ashpaq", "csi", "mahrs", "phins", "hydrins")
_NAME_RE = re.compile(r"^(?P<prefix>.*?)(?P<year>\d{4})_(?P<yday>\d{3})_(?P<sec>\d{5})(?P<ext>\..*)?$")
_PD0_EXT = (".raw", ".raw.gz")
_NOT_TEXT = (".raw", ".raw.gz", ".raw.log", ".raw.log.bin", ".raw.log.gz", ".raw.log.bin.gz", ".err", ".tmp")
_INDEX_EXT = (".raw.log.bin", ".raw.log.bin.gz", ".raw.log", ".raw.log.gz")
_HEAD = 1 << 16


class UhdasError(AdcpkitError):
    """A folder that is not a usable UHDAS cruise directory, or a device choice it cannot meet."""


@dataclass(frozen=True)
class UhdasName:
    """A UHDAS file name: prefix (ship), year, zero-based day of the year, second of the day
    (of the PC clock when the file was opened) and extension."""

    prefix: str
    year: int
    yday: int
    second: int
    ext: str

    @property
    def base(self) -> str:
        """``<prefix><yyyy>_<ddd>_<sssss>``."""
        return f"{self.prefix}{self.year:04d}_{self.yday:03d}_{self.second:05d}"

    @property
    def time_ns(self) -> int:
        """The PC-clock time in the name, int64 ns since 1970."""
        t = (np.datetime64(f"{self.year:04d}-01-01", "ns") + np.timedelta64(self.yday, "D")
             + np.timedelta64(self.second, "s"))
        return int(t.astype(np.int64))


def parse_uhdas_name(name: str) -> UhdasName | None:
    """The parts of a UHDAS file name (:class:`UhdasName`), None when it is not one."""
    m = _NAME_RE.match(Path(name).name)
    if not m:
        return None
    return UhdasName(m["prefix"], int(m["year"]), int(m["yday"]), int(m["sec"]), m["ext"] or "")


def _pd0_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir()
                  if p.is_file() and p.name.lower().endswith(_PD0_EXT) and parse_uhdas_name(p.name))


def uhdas_instruments(root: str | os.PathLike) -> list[str]:
    """The instruments of a cruise directory: the folders of ``raw/`` holding ``.raw`` files."""
    raw = Path(os.fspath(root)) / "raw"
    if not raw.is_dir():
        return []
    return sorted(d.name for d in raw.iterdir() if d.is_dir() and _pd0_files(d))


def is_uhdas_dir(path) -> bool:
    """True for a folder with ``raw/<instrument>/*.raw`` (a UHDAS cruise directory)."""
    try:
        p = Path(os.fspath(path))
    except TypeError:
        return False
    return p.is_dir() and looks_like_uhdas_dir(p)


@dataclass
class UhdasLayout:
    """A UHDAS cruise directory as found on disk (:func:`scan_uhdas`).

    Attributes
    ----------
    root : pathlib.Path
        The cruise directory.
    instrument : str
        The ``raw/`` folder of the ADCP (``os75``, ``wh300``, ...).
    bases : list of str
        File bases of the instrument's ``.raw`` files, in time order of their names.
    raw : dict of str to pathlib.Path
        The ``.raw`` file of each base.
    index : dict of str to pathlib.Path
        The per-ping index of each base: ``.raw.log.bin``, else ``.raw.log`` (``.gz`` too; bases
        without either are left out of `bases`, with a note).
    names : dict of str to UhdasName
        The parsed name of each base.
    devices : dict of str to (str, str) or None
        The (device, message) of each role of :data:`ROLES`; None: not available.
    device_messages : dict of str to set of str
        The messages each device provides (from its ``rbin`` names and its text logs' first
        bytes).
    notes : list of str
        What was left out and why.
    """

    root: Path
    instrument: str
    bases: list
    raw: dict
    index: dict
    names: dict
    devices: dict
    device_messages: dict
    notes: list = field(default_factory=list)

    def sources(self, device: str, message: str, base: str) -> list[tuple[str, Path]]:
        """The files holding `message` of `device` for `base`: ``[("rbin", path)]`` when the
        rbin exists, else ``[("text", path), ...]`` (every text log of that base), else []."""
        for rb in (self.root / "rbin" / device / f"{base}.{message}.rbin",
                   self.root / "rbin" / device / f"{base}.{message}.rbin.gz"):
            if rb.is_file():
                return [("rbin", rb)]
        d = self.root / "raw" / device
        if not d.is_dir():
            return []
        return [("text", p) for p in sorted(d.glob(f"{base}.*"))
                if p.is_file() and not p.name.lower().endswith(_NOT_TEXT)]


def _device_messages(root: Path, instruments: list[str]) -> dict[str, set[str]]:
    """The messages each serial device provides."""
    out: dict[str, set[str]] = {}
    rbin = root / "rbin"
    if rbin.is_dir():
        for d in rbin.iterdir():
            if d.is_dir():
                names = [p.name[:-3] if p.name.endswith(".gz") else p.name
                         for p in list(d.glob("*.rbin")) + list(d.glob("*.rbin.gz"))]
                msgs = {nm.split(".")[-2] for nm in names if nm.count(".") >= 2}
                out.setdefault(d.name, set()).update(m for m in msgs if m in MESSAGE_COLUMNS or m == "pat")
    for d in (root / "raw").iterdir():
        if not d.is_dir() or d.name in instruments:
            continue
        texts = sorted(p for p in d.iterdir() if p.is_file() and parse_uhdas_name(p.name)
                       and not p.name.lower().endswith(_NOT_TEXT))
        if texts:
            out.setdefault(d.name, set()).update(_peek_messages(texts[0]))
    return out


def _peek_messages(path: Path) -> set[str]:
    """The messages in the first bytes of a text log (gzip logs decompressed)."""
    import gzip

    opener = gzip.open if path.suffix.lower() == ".gz" else open
    try:
        with opener(path, "rb") as fh:
            return messages_in_text(fh.read(_HEAD))
    except OSError:
        return set()


def _rank(role: str, device: str) -> tuple[int, str]:
    pref = _PREFERRED[role]
    for i, p in enumerate(pref):
        if device == p or device.startswith(p):
            return i, device
    return len(pref), device


def _choose(role: str, spec, device_messages: dict) -> tuple[str, str] | None:
    """The (device, message) of `role`: from `spec` ("device" or "device:message"; None or "none":
    none) or the default (module docstring of :func:`scan_uhdas`)."""
    wanted = _ROLE_MESSAGES[role]
    if spec is not None:
        if str(spec).lower() == "none":
            return None
        dev, _, msg = str(spec).partition(":")
        have = device_messages.get(dev)
        if have is None:
            raise UhdasError(f"devices[{role!r}] = {spec!r}: no device {dev!r} in raw/ or rbin/; the "
                             f"devices are {sorted(device_messages)}")
        if msg:
            if msg not in have or msg not in wanted:
                raise UhdasError(f"devices[{role!r}] = {spec!r}: {dev} has messages {sorted(have)}; "
                                 f"{role} reads {list(wanted)}")
            return dev, msg
        for m in wanted:
            if m in have:
                return dev, m
        raise UhdasError(f"devices[{role!r}] = {spec!r}: {dev} has messages {sorted(have)}, none of "
                         f"{list(wanted)} (what {role} reads)")
    cands = []
    for dev, have in device_messages.items():
        if role == "heading" and dev.startswith(_ATTITUDE_DEVICES):
            continue  # an attitude sensor's own HDT is not the gyro
        for k, m in enumerate(wanted):
            if m in have:
                cands.append((_rank(role, dev), k, dev, m))
                break
    if not cands:
        return None
    cands.sort()
    return cands[0][2], cands[0][3]


def scan_uhdas(root: str | os.PathLike, instrument: str | None = None, devices: dict | None = None) -> UhdasLayout:
    """Find the files of a UHDAS cruise directory.

    Parameters
    ----------
    root : str or path-like
        The cruise directory (with ``raw/`` and usually ``rbin/``).
    instrument : str, optional
        The ADCP's ``raw/`` folder, e.g. ``"os75"`` (default: the only one).
    devices : dict, optional
        ``{"position": ..., "heading": ..., "attitude": ...}``, each a device folder name
        (``"gpsnav"``), ``"device:message"`` (``"ashtech:adu"``) or None/``"none"`` for none.
        Roles not given are chosen from what is present: positions from ``gpsnav`` (else a
        device named ``gps*``, else POS MV, Seapath, Ashtech); the gyro from ``gyro*`` (an
        attitude sensor's own HDT never counts as the gyro); attitude from POS MV ``pmv``,
        else Seapath ``sea``, else Ashtech ``paq``/``adu``.

    Returns
    -------
    UhdasLayout

    Raises
    ------
    UhdasError
        No ``raw/<instrument>/*.raw``; an unknown or ambiguous instrument; a device choice the
        directory cannot meet; no position device at all.
    """
    root = Path(os.fspath(root))
    insts = uhdas_instruments(root)
    if not insts:
        raise UhdasError(f"{root}: not a UHDAS cruise directory (no raw/<instrument>/*.raw files)")
    if instrument is None:
        if len(insts) > 1:
            raise UhdasError(f"{root} holds raw data of {len(insts)} instruments {insts}; choose one with "
                             "instrument='<name>' (--instrument)")
        instrument = insts[0]
    if instrument not in insts:
        raise UhdasError(f"{root}: no raw/{instrument}/*.raw; the instruments here are {insts}")
    unknown = set(devices or {}) - set(ROLES)
    if unknown:
        raise UhdasError(f"devices: unknown role(s) {sorted(unknown)}; the roles are {list(ROLES)}")
    folder = root / "raw" / instrument
    notes: list[str] = []
    raw, index, names = {}, {}, {}
    for p in _pd0_files(folder):
        nm = parse_uhdas_name(p.name)
        b = nm.base
        idx = next((q for q in (folder / f"{b}{ext}" for ext in _INDEX_EXT) if q.is_file()), None)
        if idx is None:
            notes.append(f"{p.name}: no .raw.log.bin or .raw.log beside it (no ping times); left out")
            continue
        raw[b], index[b], names[b] = p, idx, nm
    bases = sorted(raw, key=lambda b: (names[b].time_ns, b))
    if not bases:
        raise UhdasError(f"{folder}: no .raw file has its ping index (.raw.log.bin or .raw.log)")
    dm = _device_messages(root, insts)
    chosen = {role: _choose(role, (devices or {}).get(role), dm) for role in ROLES}
    if chosen["position"] is None:
        raise UhdasError(f"{root}: no device with GGA positions (gps) in raw/ or rbin/ (devices: "
                         f"{ {k: sorted(v) for k, v in dm.items()} }); the ping times need GPS")
    return UhdasLayout(root, instrument, bases, raw, index, names, chosen, dm, notes)
