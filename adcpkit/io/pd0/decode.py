"""Decoding the blocks of a set of ensembles into arrays: the leaders, the cells x beams
profile blocks and bottom track.

Each data type is decoded for all the ensembles at once through structured dtypes laid over the
file buffer (zero-copy strided views for regularly spaced ensembles, gathered pieces otherwise:
:class:`BlockDecoder`). Each decoder takes the ensembles it is given (one profile today) and
returns ``name -> (dims, values, attrs)`` for the Dataset.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from adcpkit.io.pd0._helpers import _attrs, _datetime64, _u16
from adcpkit.io.pd0.layouts import (
    BOTTOM_TRACK,
    BT_FIELDS,
    CORRELATION,
    ECHO_INTENSITY,
    FIXED_LEADER,
    PERCENT_GOOD,
    UP_BIT,
    VELOCITY,
    VL_FIELDS,
    attrs_from_fixed_leader,
    dtype_from_fields,
)
from adcpkit.io.pd0.scan import HeaderWalk

__all__ = ["PROFILE_BLOCKS", "BlockDecoder", "CellGeometry", "VariableLeader", "decode_bottom_track",
           "decode_cell_block", "decode_cell_geometry", "decode_profile_blocks", "decode_variable_leader",
           "variables_from_geometry"]

_PIECE = 8192  # records per piece in the block decoders (bounds temporaries)

#: The cells x beams blocks: ID -> (variable, units, long name).
PROFILE_BLOCKS = {
    VELOCITY: ("velocity", "m s-1", "velocity in the file's coordinate system (beam velocities positive "
               "toward the transducer; earth: east, north, up, error)"),
    CORRELATION: ("correlation", "1", "correlation magnitude (0-255)"),
    ECHO_INTENSITY: ("echo_intensity", "1", "echo intensity, counts (about 0.45 dB per count)"),
    PERCENT_GOOD: ("percent_good", "percent", "percent good"),
}


def _record_views(raw: bytes, b: np.ndarray, addr: np.ndarray,
                  dtype: np.dtype) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield ``(i0, i1, records)`` with `records` the structured records at ``addr[i0:i1]``.

    Evenly spaced addresses become zero-copy strided views of the buffer; irregular ones are
    gathered in pieces. Addresses must be increasing and every record must lie in the buffer.
    """
    n = addr.size
    if n == 0:
        return
    size = dtype.itemsize
    d = np.diff(addr)
    breaks = np.flatnonzero(d[1:] != d[:-1]) + 1 if n > 2 else np.zeros(0, np.int64)
    if breaks.size > max(16, n // 32):  # irregular spacing: gather
        ar = np.arange(size, dtype=np.int64)
        for i0 in range(0, n, _PIECE):
            i1 = min(n, i0 + _PIECE)
            rows = b[addr[i0:i1, None] + ar]
            yield i0, i1, rows.view(dtype)[:, 0]
        return
    bnd = np.concatenate([breaks, [max(n - 1, 0)]])
    i = 0
    while i < n:
        if i == n - 1:
            j = n
            step = size
        else:
            k = int(bnd[np.searchsorted(bnd, i, side="right")])
            j = k + 1  # d[i:k] constant, so addr[i:k+1] is evenly spaced
            step = int(d[i])
        for p0 in range(i, j, _PIECE):
            p1 = min(j, p0 + _PIECE)
            rec = np.ndarray((p1 - p0,), dtype=dtype, buffer=raw, offset=int(addr[p0]),
                             strides=(step,))
            yield p0, p1, rec
        i = j


class BlockDecoder:
    """The blocks of a walked file, as structured records.

    Parameters
    ----------
    raw : bytes
        The file.
    b : numpy.ndarray
        The same bytes as uint8.
    walk : HeaderWalk
        Its header walk.
    anomalies : list
        Where ``(byte_offset, "short_block")`` is appended for every block shorter than its
        configuration requires.
    """

    def __init__(self, raw: bytes, b: np.ndarray, walk: HeaderWalk, anomalies: list):
        self.raw, self.b, self.w, self.anomalies = raw, b, walk, anomalies
        self._first: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def first_block(self, bid: int) -> tuple[np.ndarray, np.ndarray]:
        """Address and length of the first block `bid` of every ensemble (-1 / 0 where absent).

        Computed once per ID (the arrays are shared: do not modify them); from the one layout
        of a regular file (:class:`~adcpkit.io.pd0.scan.BlockLayout`) without a search of the
        block table."""
        got = self._first.get(bid)
        if got is not None:
            return got
        n = self.w.starts.size
        lay = self.w.layout
        if lay is not None:
            j = np.flatnonzero(lay.ids == bid)
            if j.size:
                addr = self.w.starts + lay.offsets[j[0]]
                length = np.full(n, lay.lengths[j[0]], np.int64)
            else:
                addr, length = np.full(n, -1, np.int64), np.zeros(n, np.int64)
        else:
            sel = np.flatnonzero(self.w.blk_id == bid)
            addr = np.full(n, -1, np.int64)
            length = np.zeros(n, np.int64)
            e = self.w.blk_ens[sel]  # sorted: the block table is in file order
            first = np.flatnonzero(np.concatenate([[True], e[1:] != e[:-1]])) if e.size else e
            addr[e[first]] = self.w.blk_addr[sel[first]]
            length[e[first]] = self.w.blk_len[sel[first]]
        addr.flags.writeable = False
        length.flags.writeable = False
        self._first[bid] = (addr, length)
        return addr, length

    def records(self, addr: np.ndarray, dtype: np.dtype):
        """Yield ``(rows, records)`` for the present (addr >= 0) entries of `addr`."""
        pres = np.flatnonzero(addr >= 0)
        full = pres.size == addr.size
        for i0, i1, rec in _record_views(self.raw, self.b, addr[pres], dtype):
            yield (slice(i0, i1) if full else pres[i0:i1]), rec

    def gather(self, addr: np.ndarray, dtype: np.dtype) -> np.ndarray:
        """The records at `addr` as one structured array (zeros where absent, addr < 0): a
        read-only strided view of the buffer when every entry is present and evenly spaced
        (a regular file), else a copy."""
        n = addr.size
        if n and addr[0] >= 0:
            step = int(addr[1] - addr[0]) if n > 1 else dtype.itemsize
            if step > 0 and (n == 1 or bool((np.diff(addr) == step).all())):
                return np.ndarray((n,), dtype=dtype, buffer=self.raw, offset=int(addr[0]), strides=(step,))
        out = np.zeros(n, dtype)
        for rows, rec in self.records(addr, dtype):
            out[rows] = rec
        return out

    def block(self, ens: np.ndarray, bid: int, need: int, cap: int | None = None):
        """Addresses (-1 absent) and common record size of block `bid` for ensembles `ens`."""
        addr, length = self.first_block(bid)
        addr, length = addr[ens].copy(), length[ens]
        short = (addr >= 0) & (length < need)
        for a in addr[short]:
            self.anomalies.append((int(a), "short_block"))
        addr[short] = -1
        ok = addr >= 0
        size = int(length[ok].min()) if ok.any() else need
        if cap is not None:
            size = min(size, cap)
        return addr, max(size, need)


# ---------------------------------------------------------------------------------------------
# fixed leader: the configuration and the fields that drift from ensemble to ensemble


@dataclass(frozen=True, slots=True)
class CellGeometry:
    """The configuration of a profile and its per-ensemble fixed-leader fields.

    Attributes
    ----------
    cfg : dict
        Configuration attributes (:func:`~adcpkit.io.pd0.layouts.attrs_from_fixed_leader`) of the
        reference ensemble; ``orientation`` is "mixed" when the beam facing varies.
    n_beams : int
        Beams (or velocity components), from the first ensemble.
    n_cells : numpy.ndarray
        Cell count of each ensemble (int64).
    cell_size, bin1_distance, blank : numpy.ndarray
        Per ensemble, m.
    up : numpy.ndarray
        Beam facing of each ensemble (bool, True up).
    varying : list of str
        The fields among ``n_cells``, ``cell_size``, ``bin1_distance``, ``blank``,
        ``orientation`` that vary.
    k0 : int
        The reference ensemble (of the largest cell count when it varies, else the first).
    """

    cfg: dict
    n_beams: int
    n_cells: np.ndarray
    cell_size: np.ndarray
    bin1_distance: np.ndarray
    blank: np.ndarray
    up: np.ndarray
    varying: list
    k0: int

    @property
    def max_cells(self) -> int:
        """The largest cell count (the ``depth_cell`` size)."""
        return int(self.n_cells.max())


def decode_cell_geometry(dec: BlockDecoder, ens: np.ndarray, fl_addr: np.ndarray, id_add: int) -> CellGeometry:
    """The configuration and per-ensemble fixed-leader fields of ensembles `ens` (fixed leaders
    at `fl_addr`, block-ID set `id_add`)."""
    b = dec.b
    fl_len = int(dec.first_block(FIXED_LEADER + id_add)[1][ens[0]])
    fl0 = bytes(b[fl_addr[0]:fl_addr[0] + min(fl_len, 59)])
    cfg = attrs_from_fixed_leader(fl0)
    nb = int(cfg["n_beams"])
    # per-ensemble fixed-leader fields that drift without a change of configuration
    ncs = b[fl_addr + 9].astype(np.int64)
    cell = _u16(b, fl_addr + 12) / 100.0
    bin1 = _u16(b, fl_addr + 32) / 100.0
    blank = _u16(b, fl_addr + 14) / 100.0
    up = (b[fl_addr + 4] & UP_BIT) != 0
    varying = [name for name, x in (("n_cells", ncs), ("cell_size", cell), ("bin1_distance", bin1),
                                    ("blank", blank), ("orientation", up)) if np.any(x != x[0])]
    if "n_cells" in varying:  # describe the profile by its largest cell count
        k0 = int(np.argmax(ncs))
        cfg = attrs_from_fixed_leader(bytes(b[fl_addr[k0]:fl_addr[k0] + min(fl_len, 59)]))
    else:
        k0 = 0
    if "orientation" in varying:
        cfg["orientation"] = "mixed"
    return CellGeometry(cfg, nb, ncs, cell, bin1, blank, up, varying, k0)


def variables_from_geometry(geom: CellGeometry) -> dict:
    """``orientation``, ``cell_size``, ``bin1_distance`` on ``time``, and with varying cells
    ``blank``, ``n_cells_used`` and the per-ensemble cell-centre ``distance``."""
    data: dict = {}
    ncs, cell, bin1 = geom.n_cells, geom.cell_size, geom.bin1_distance
    data["orientation"] = (("time",), np.where(geom.up, "up", "down"), _attrs(
        "", "beam facing of the ensemble (system configuration bit 7, set by the tilt sensor)",
        comment="velocities of each ensemble are transformed with its own orientation"))
    data["cell_size"] = (("time",), cell, _attrs(
        "m", "depth cell size of the ensemble (fixed leader)"))
    data["bin1_distance"] = (("time",), bin1, _attrs(
        "m", "distance from the transducer to the centre of cell 1 (fixed leader; moves with the "
        "sound speed)"))
    if {"n_cells", "cell_size", "blank"} & set(geom.varying):
        data["blank"] = (("time",), geom.blank, _attrs(
            "m", "blank after transmit of the ensemble (fixed leader)"))
    if {"n_cells", "cell_size", "bin1_distance"} & set(geom.varying):
        data["n_cells_used"] = (("time",), ncs.astype(np.int16), _attrs(
            "1", "number of depth cells recorded in the ensemble (cells beyond it are NaN)"))
        k = np.arange(geom.max_cells, dtype=np.float32)
        d = bin1.astype(np.float32)[:, None] + cell.astype(np.float32)[:, None] * k
        d[k[None, :] >= ncs[:, None]] = np.nan
        data["distance"] = (("time", "depth_cell"), d, _attrs(
            "m", "distance from the transducer to the cell centre along the instrument axis, per "
            "ensemble (NaN beyond the ensemble's cell count)"))
    return data


# ---------------------------------------------------------------------------------------------
# variable leader


@dataclass(frozen=True, slots=True)
class VariableLeader:
    """The decoded variable leaders of a set of ensembles.

    Attributes
    ----------
    variables : dict
        ``name -> (dims, values, attrs)``: ``ensemble_number``, ``rtc_time``, ``heading``,
        ``pitch``, ``roll`` (degrees), ``temperature`` (degC), ``sound_speed`` (m/s), ...
    time : numpy.ndarray
        Ensemble time, ``datetime64[ns]``: the Y2K clock where valid, else the RTC.
    rtc_time : numpy.ndarray
        The RTC field (two-digit year), ``datetime64[ns]``.
    clock : str
        Which clock ``time`` is.
    """

    variables: dict
    time: np.ndarray
    rtc_time: np.ndarray
    clock: str


def _clocks_from_leader(vl: np.ndarray, names) -> tuple[np.ndarray, np.ndarray, str]:
    """(time, rtc_time, clock description) of decoded variable-leader records."""
    rtc = vl["rtc"]
    yy = rtc["f0"].astype(np.int64)
    rtc_time = _datetime64(np.where(yy < 80, 2000 + yy, 1900 + yy), rtc["f1"], rtc["f2"],
                           rtc["f3"], rtc["f4"], rtc["f5"], rtc["f6"])
    if "y2k" in names:
        y = vl["y2k"]
        y2k_time = _datetime64(y["f0"].astype(np.int64) * 100 + y["f1"], y["f2"], y["f3"],
                               y["f4"], y["f5"], y["f6"], y["f7"])
        time = np.where(np.isnat(y2k_time), rtc_time, y2k_time)
        clock = "Y2K real-time clock of the instrument (variable leader bytes 58-65)"
    else:
        time = rtc_time
        clock = "real-time clock of the variable leader (bytes 5-11, two-digit year)"
    return time, rtc_time, clock


def decode_variable_leader(dec: BlockDecoder, vl_addr: np.ndarray, vl_len: np.ndarray) -> VariableLeader:
    """Decode the variable leaders at `vl_addr` (lengths `vl_len`, bytes)."""
    size = int(min(vl_len.min(), 65))
    vdt = dtype_from_fields(VL_FIELDS, max(size, 34))
    vl = dec.gather(vl_addr, vdt)
    time, rtc_time, clock = _clocks_from_leader(vl, vdt.names)
    data: dict = {}

    def put(name, values, attrs):
        data[name] = (("time",), values, attrs)

    put("ensemble_number", vl["ens"].astype(np.int64) + 65536 * vl["ens_msb"].astype(np.int64),
        _attrs("1", "ensemble number (with the high byte counting 65536s)"))
    put("rtc_time", rtc_time, _attrs(
        "", "variable-leader RTC field (the PC clock in VmDas files; not UTC)"))
    put("heading", vl["heading"] / 100.0, _attrs(
        "degree", "instrument heading, clockwise from north (as recorded, EB applied by the instrument)",
        "platform_orientation"))
    put("pitch", vl["pitch"] / 100.0, _attrs("degree", "instrument pitch (tilt 1)", "platform_pitch"))
    put("roll", vl["roll"] / 100.0, _attrs("degree", "instrument roll (tilt 2)", "platform_roll"))
    put("temperature", vl["temp"] / 100.0, _attrs(
        "degree_Celsius", "transducer temperature", "sea_water_temperature"))
    put("sound_speed", vl["c"].astype(float), _attrs(
        "m s-1", "speed of sound used by the instrument", "speed_of_sound_in_sea_water"))
    put("salinity", vl["salinity"].astype(float), _attrs(
        "1e-3", "salinity used by the instrument", "sea_water_salinity"))
    put("transducer_depth", vl["xdcr_depth"] / 10.0, _attrs(
        "m", "depth of transducer used by the instrument"))
    put("bit_result", vl["bit"].copy(), _attrs("1", "built-in test result word"))
    if "pitch_std" in vdt.names:
        put("heading_std", vl["hdg_std"].astype(float), _attrs(
            "degree", "standard deviation of heading within the ensemble"))
        put("pitch_std", vl["pitch_std"] / 10.0, _attrs(
            "degree", "standard deviation of pitch within the ensemble"))
        put("roll_std", vl["roll_std"] / 10.0, _attrs(
            "degree", "standard deviation of roll within the ensemble"))
    if "pressure" in vdt.names:
        put("pressure", vl["pressure"] / 1000.0, _attrs(
            "dbar", "pressure at transducer", "sea_water_pressure"))
    if "status" in vdt.names:
        put("error_status", vl["status"].copy(), _attrs("1", "error status word"))
    return VariableLeader(data, time, rtc_time, clock)


# ---------------------------------------------------------------------------------------------
# cells x beams blocks


def decode_cell_block(dec: BlockDecoder, ens: np.ndarray, bid: int, ncs: np.ndarray, nb: int, kind: str):
    """Decode a cells x beams block (velocity int16, or uint8 kinds) for ensembles `ens`.

    `ncs` is the cell count of each ensemble. With one count for all ensembles the block is
    decoded in one pass (uint8 kinds stay uint8 when every ensemble has the block); with
    adaptive cells each count is decoded separately into float32 on the largest count, NaN
    beyond an ensemble's own count. None when no ensemble has the block.
    """
    nc = int(ncs[0])
    if ncs.size and not np.all(ncs == nc):
        out = np.full((ens.size, int(ncs.max()), nb), np.nan, np.float32)
        found = False
        for k in np.unique(ncs).tolist():
            sel = np.flatnonzero(ncs == k)
            part = decode_cell_block(dec, ens[sel], bid, ncs[sel], nb, kind)
            if part is not None:
                out[sel, :k] = part
                found = True
        return out if found else None
    n = ens.size
    itemtype = "<i2" if kind == "velocity" else "u1"
    isz = np.dtype(itemtype).itemsize
    addr, _ = dec.block(ens, bid, 2 + isz * nc * nb)
    if not (addr >= 0).any():
        return None
    dt = np.dtype({"names": ["v"], "formats": [(itemtype, (nc, nb))], "offsets": [2],
                   "itemsize": 2 + isz * nc * nb})
    all_present = bool((addr >= 0).all())
    if all_present:
        out = np.empty((n, nc, nb), np.float32 if kind == "velocity" else np.uint8)
    else:
        out = np.full((n, nc, nb), np.nan, np.float32)
    for rows, rec in dec.records(addr, dt):
        v = rec["v"]
        if kind == "velocity":
            if isinstance(rows, slice):  # write in place
                _velocity_into(out[rows], v)
            else:
                tmp = np.empty(v.shape, np.float32)
                _velocity_into(tmp, v)
                out[rows] = tmp
        else:
            out[rows] = v
    return out


_VELOCITY_PIECE = 1024  # records per cache-sized piece of the velocity conversion


def _velocity_into(out: np.ndarray, v: np.ndarray) -> None:
    """``out = v / 1000`` (float32, m/s) with NaN where `v` is -32768 (no data), `v` the int16
    (mm/s) velocities of a strided view of the file: copied piece by piece into a small
    contiguous buffer first, so the conversion and the mask read it from the cache."""
    n = v.shape[0]
    tmp = np.empty((min(n, _VELOCITY_PIECE),) + v.shape[1:], np.int16)
    for p0 in range(0, n, _VELOCITY_PIECE):
        p1 = min(n, p0 + _VELOCITY_PIECE)
        t = tmp[:p1 - p0]
        t[...] = v[p0:p1]
        o = out[p0:p1]
        np.multiply(t, np.float32(1e-3), out=o, dtype=np.float32)
        np.copyto(o, np.float32(np.nan), where=t == -32768)


def decode_profile_blocks(dec: BlockDecoder, ens: np.ndarray, id_add: int, geom: CellGeometry) -> dict:
    """``velocity``, ``correlation``, ``echo_intensity``, ``percent_good`` (those present) of
    ensembles `ens` on (time, depth_cell, beam)."""
    data: dict = {}
    for bid, (name, units, long_name) in PROFILE_BLOCKS.items():
        kind = "velocity" if bid == VELOCITY else "u1"
        arr = decode_cell_block(dec, ens, bid + id_add, geom.n_cells, geom.n_beams, kind)
        if arr is not None:
            data[name] = (("time", "depth_cell", "beam"), arr, _attrs(units, long_name))
    return data


# ---------------------------------------------------------------------------------------------
# bottom track


def decode_bottom_track(dec: BlockDecoder, ens: np.ndarray, nb: int) -> dict:
    """``bt_velocity``, ``bt_range``, ``bt_correlation``, ``bt_amplitude``,
    ``bt_percent_good`` on (time, beam) of ensembles `ens` (empty without bottom track)."""
    n = ens.size
    bt_addr, bt_size = dec.block(ens, BOTTOM_TRACK, 44, cap=81)
    if not (bt_addr >= 0).any():
        return {}
    bdt = dtype_from_fields(BT_FIELDS, bt_size)
    btv = np.full((n, 4), np.nan)
    btr = np.full((n, 4), np.nan)
    btc = np.full((n, 4), np.nan)
    bta = np.full((n, 4), np.nan)
    btp = np.full((n, 4), np.nan)
    btd = np.full(n, np.nan)
    for rows, rec in dec.records(bt_addr, bdt):
        v = rec["vel"].astype(float)
        v[rec["vel"] == -32768] = np.nan
        btv[rows] = v / 1000.0
        r = rec["range"].astype(np.int64)
        if "range_msb" in bdt.names:
            r = r + 65536 * rec["range_msb"].astype(np.int64)
        rr = r / 100.0
        rr[r == 0] = np.nan
        btr[rows] = rr
        btc[rows], bta[rows], btp[rows] = rec["corr"], rec["amp"], rec["pg"]
        if "max_depth" in bdt.names:
            btd[rows] = rec["max_depth"] / 10.0
    dims = ("time", "beam")
    return {
        "bt_velocity": (dims, btv[:, :nb] if nb < 4 else btv, _attrs(
            "m s-1", "bottom-track velocity in the file's coordinate system (NaN: no detection)")),
        "bt_range": (dims, btr[:, :nb] if nb < 4 else btr, _attrs(
            "m", "bottom-track range along the vertical, per beam (NaN: no detection)")),
        "bt_correlation": (dims, btc[:, :nb] if nb < 4 else btc, _attrs(
            "1", "bottom-track correlation magnitude")),
        "bt_amplitude": (dims, bta[:, :nb] if nb < 4 else bta, _attrs(
            "1", "bottom-track evaluation amplitude, counts")),
        "bt_percent_good": (dims, btp[:, :nb] if nb < 4 else btp, _attrs(
            "percent", "bottom-track percent good")),
    }
