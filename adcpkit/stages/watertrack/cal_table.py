"""The CODAS ``.cal`` table of water-track points: its 11 columns, the pycurrents ``Wtplot``
dtype, the CF attributes of every event variable, and reading a ``.cal`` file (method notes §8.1).
"""

from __future__ import annotations

import io

import numpy as np
import xarray as xr

from adcpkit.core.schema import CONVENTIONS

__all__ = ["CAL_COLUMNS", "WTPLOT_DTYPE", "EVENT_ATTRS", "empty_events", "events_from_cal"]

#: The 11 columns of the CODAS ``.cal`` file, in order (method notes §8.1).
CAL_COLUMNS = ("updn", "t", "nabs", "nfix", "du", "dv", "var", "mvar", "dt", "amp", "ph")
#: The numpy dtype with which pycurrents ``Wtplot.get_data`` reads a ``.cal`` file.
WTPLOT_DTYPE = np.dtype({"names": list(CAL_COLUMNS),
                         "formats": [np.int8, np.float64, np.int64, np.int64] + [np.float64] * 7})

#: CF attributes (``units``, ``long_name``, flags) of every variable of an events Dataset.
EVENT_ATTRS = {
    "updn": {"units": "1", "long_name": "event type: +1 acceleration, -1 deceleration, +2 right turn, -2 left turn",
             "flag_values": np.array([-2, -1, 1, 2], np.int8),
             "flag_meanings": "turn_left deceleration acceleration turn_right"},
    "t": {"units": "days", "long_name": "decimal day of the middle fix of the window"},
    "nabs": {"units": "1", "long_name": "ensembles of the window with a reference-layer velocity"},
    "nfix": {"units": "1", "long_name": "ensemble-end positions (fixes) in the window"},
    "du": {"units": "m s-1", "long_name": "jump of eastward ship velocity relative to the reference layer (after - before)"},
    "dv": {"units": "m s-1", "long_name": "jump of northward ship velocity relative to the reference layer (after - before)"},
    "var": {"units": "m2 s-2", "long_name": "variance of the absolute reference-layer velocity over the window, unshifted fixes"},
    "mvar": {"units": "m2 s-2", "long_name": "minimised variance of the absolute reference-layer velocity over fix time shifts"},
    "dt": {"units": "s", "long_name": "time shift minimising the variance, fix minus PC (fixes read at t + dt)"},
    "amp": {"units": "1", "long_name": "amplitude (scale factor multiplying the measured velocity)"},
    "ph": {"units": "degree", "long_name": "phase, counter-clockwise from the gyro forward axis to the transducer forward axis"},
    "du_gps": {"units": "m s-1", "long_name": "jump of eastward ship velocity over ground from fixes (after - before)"},
    "dv_gps": {"units": "m s-1", "long_name": "jump of northward ship velocity over ground from fixes (after - before)"},
    "speed_before": {"units": "m s-1", "long_name": "ship speed relative to the reference layer, before set"},
    "speed_after": {"units": "m s-1", "long_name": "ship speed relative to the reference layer, after set"},
    "course_change": {"units": "degree", "long_name": "course change relative to the water, clockwise positive"},
    "ph_hdg_se": {"units": "degree", "long_name": "heading-correction uncertainty of the event phase (mean of heading_correction_se over the window)"},
    "hdg_gap": {"units": "1", "long_name": "id of the filled heading-correction run the window touches (-1: none); events sharing one have correlated heading errors"},
    "source_max": {"units": "1", "long_name": "worst heading-correction source in the window (0 attitude, 1 interpolated, 2 model, -1 unknown)"},
    "ph_schuler": {"units": "degree", "long_name": "predicted Schuler deflection of the event phase for unit gain K = 1, relative to its mean underway (gyro-only cruises)"},
    "lever_gu": {"units": "s-1", "long_name": "eastward part of the lever-arm regressor g of the event (GPS jump error per metre of lever arm)"},
    "lever_gv": {"units": "s-1", "long_name": "northward part of the lever-arm regressor g of the event"},
    "layer_depth": {"units": "m", "long_name": "mean depth of the reference bins the event's sets share"},
    "depth_factor": {"units": "1", "long_name": "factor referring the event amplitude to the nominal reference-layer centre, 1 + slope (z_ref - layer_depth)/100 m"},
    "n_hdg_se": {"units": "1", "long_name": "ensembles of the window with a finite heading_correction_se"},
    "i_start": {"units": "1", "long_name": "index of the window's first ensemble in the (averaged) cruise"},
    "time_start_window": {"long_name": "end time of the window's ensemble 0 (UTC)"},
    "time_end_window": {"long_name": "end time of the window's last ensemble (UTC)"},
    "edited": {"units": "1", "long_name": "point kept by the adcpcal editing (CODAS 'edited points')"},
}


def empty_events(attrs: dict) -> xr.Dataset:
    """An events Dataset of length 0 (no event found) with the column dtypes and `attrs`."""
    ds = xr.Dataset(coords={"event": np.arange(0)})
    for name in CAL_COLUMNS + ("du_gps", "dv_gps", "speed_before", "speed_after", "course_change"):
        dtype = np.int8 if name == "updn" else (np.int64 if name in ("nabs", "nfix") else float)
        ds[name] = ("event", np.zeros(0, dtype), dict(EVENT_ATTRS[name]))
    ds["source_max"] = ("event", np.zeros(0, np.int8), dict(EVENT_ATTRS["source_max"]))
    ds["i_start"] = ("event", np.zeros(0, np.int64), dict(EVENT_ATTRS["i_start"]))
    ds = ds.assign_coords(time=("event", np.zeros(0, "datetime64[ns]")))
    ds.attrs = attrs
    return ds


def events_from_cal(text: str) -> xr.Dataset:
    """Read the text of a CODAS ``.cal`` file (11 columns; ``%`` or ``#`` comments) into an
    events Dataset (the pycurrents ``Wtplot`` dtype :data:`WTPLOT_DTYPE`).

    Parameters
    ----------
    text : str
        File contents (not a path: ``events_from_cal(Path(p).read_text())``).
    """
    comment = "%" if any(ln.lstrip().startswith("%") for ln in text.splitlines()) else "#"
    rec = np.loadtxt(io.StringIO(text), dtype=WTPLOT_DTYPE, comments=comment, ndmin=1)
    ds = xr.Dataset({name: ("event", rec[name], dict(EVENT_ATTRS[name])) for name in CAL_COLUMNS},
                    coords={"event": np.arange(rec.size)})
    ds.attrs = {"title": "water-track calibration points read from a .cal file",
                "Conventions": CONVENTIONS, "phase_prior_deg": 0.0}
    return ds
