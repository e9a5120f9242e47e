"""adcpkit: a notebook-driven workbench for shipboard ADCP calibration.

Entry points
------------
- :func:`open_cruise`, :func:`save_cruise`, :func:`check_cruise`: the cruise data model
  (docs/data-model.md) on disk and in memory.
- :func:`open_sample`: the sample cruises shipped in ``data/sample``.
- :func:`read_pd0`, :func:`read_nmea`: instrument files (TRDI PD0, NMEA logs);
  :func:`read_vmdas`, :func:`read_winriver`: instrument files to a cruise Dataset.
- :func:`average_pings`: raw pings (ENR with N1R/N2R logs) to a cruise Dataset of ensembles,
  heading-corrected ping by ping (:mod:`adcpkit.pings`).
- :mod:`adcpkit.simulate`: ``simulate.cruise(preset, seed, **overrides) -> (cruise, truth)``.
- :func:`calibrate`: the whole calibration chain (heading correction, bottom track, water
  track, combination, rotation, check) -> :class:`~adcpkit.calibration.CalibrationResult`.
- Beyond CODAS: :func:`transducer_offset` (transducer position relative to the GPS antenna,
  with SEs), :func:`calibrate_by_depth` (A and φ per depth layer, constant-with-depth test),
  :func:`calibration_history` (one row per cruise, jumps between cruises).

The names are imported on first use (``adcpkit.calibrate`` imports the calibration modules
then), so that ``import adcpkit`` and the command line start fast.
"""

from __future__ import annotations

import importlib

from ._version import __version__

# public name -> module that defines it (None: the name is a submodule)
_LAZY = {
    "simulate": None,
    "CalibrationResult": ".calibration", "calibrate": ".calibration",
    "open_cruise": ".io", "read_nmea": ".io", "read_pd0": ".io", "read_vmdas": ".io",
    "read_winriver": ".io", "save_cruise": ".io",
    "open_sample": ".sample", "sample_path": ".sample",
    "check_cruise": ".schema",
    "transducer_offset": ".offset", "calibrate_by_depth": ".bydepth",
    "calibration_history": ".history",
    "average_pings": ".pings",
}

__all__ = ["__version__", "open_cruise", "save_cruise", "check_cruise", "open_sample",
           "sample_path", "simulate", "read_pd0", "read_nmea", "read_vmdas", "read_winriver", "calibrate", "CalibrationResult",
           "transducer_offset", "calibrate_by_depth", "calibration_history", "average_pings"]


def __getattr__(name: str):
    if name in _LAZY:
        module = _LAZY[name]
        value = (importlib.import_module(f".{name}", __name__) if module is None
                 else getattr(importlib.import_module(module, __name__), name))
        globals()[name] = value
        return value
    try:  # submodules used as attributes: adcpkit.watertrack.markdown_table in a notebook
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as err:
        if err.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(__all__))
