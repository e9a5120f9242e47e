"""adcpkit: a notebook-driven workbench for shipboard ADCP calibration.

Entry points
------------
- :func:`open_cruise`, :func:`save_cruise`, :func:`check_cruise`: the cruise data model
  (docs/data-model.md) on disk and in memory.
- :func:`open_sample`: the sample cruises shipped in ``data/sample``.
- :func:`read_pd0`, :func:`read_nmea`: instrument files (TRDI PD0, NMEA logs);
  :func:`read_vmdas`, :func:`read_winriver`: instrument files to a cruise Dataset.
- :func:`average_pings`: raw pings (ENR with N1R/N2R logs) to a cruise Dataset of ensembles,
  heading-corrected ping by ping (:mod:`adcpkit.stages.pings`).
- :mod:`adcpkit.simulate`: ``simulate.cruise(preset, seed, **overrides) -> (cruise, truth)``.
- :func:`calibrate`: the whole calibration chain (heading correction, bottom track, water
  track, combination, rotation, check) -> :class:`~adcpkit.chain.calibration.CalibrationResult`.
- ``adcpkit.report(run_dir)``: the calibration section of a cruise report (HTML, LaTeX, PDF)
  from a run folder, as ``adcpkit report RUN_DIR`` writes it (:mod:`adcpkit.report.section`;
  the :mod:`adcpkit.report` package is callable and keeps its rendering modules).
- Beyond CODAS: :func:`transducer_offset` (transducer position relative to the GPS antenna,
  with SEs), :func:`calibrate_by_depth` (A and φ per depth layer, constant-with-depth test),
  :func:`calibration_history` (one row per cruise, jumps between cruises).

The package's folders follow the method: :mod:`adcpkit.core` (data model, geometry),
:mod:`adcpkit.io` (readers, writers), :mod:`adcpkit.stages` (one per step),
:mod:`adcpkit.chain` (calibrate and the run folder), :mod:`adcpkit.report` (everything that
renders) and :mod:`adcpkit.ui` (command line, widgets); imports run ui → chain → stages →
core, io.

The names are imported on first use (``adcpkit.calibrate`` imports the calibration modules
then), so that ``import adcpkit`` and the command line start fast.
"""

from __future__ import annotations

import importlib

from adcpkit._version import __version__

# public name -> module that defines it (None: the name is a submodule)
_LAZY = {
    "simulate": None, "core": None, "io": None, "stages": None, "chain": None, "report": None, "ui": None,
    "exceptions": None,
    "CalibrationResult": ".chain.calibration", "calibrate": ".chain.calibration",
    "open_cruise": ".io", "read_nmea": ".io", "read_pd0": ".io", "read_vmdas": ".io",
    "read_winriver": ".io", "save_cruise": ".io",
    "open_sample": ".io.sample", "sample_path": ".io.sample",
    "check_cruise": ".core.schema",
    "transducer_offset": ".stages.offset", "calibrate_by_depth": ".stages.bydepth",
    "calibration_history": ".stages.history",
    "average_pings": ".stages.pings",
}

__all__ = ["__version__", "open_cruise", "save_cruise", "check_cruise", "open_sample",
           "sample_path", "simulate", "read_pd0", "read_nmea", "read_vmdas", "read_winriver", "calibrate",
           "CalibrationResult", "transducer_offset", "calibrate_by_depth", "calibration_history", "average_pings",
           "core", "io", "stages", "chain", "report", "ui"]


def __getattr__(name: str):
    if name in _LAZY:
        module = _LAZY[name]
        value = (importlib.import_module(f".{name}", __name__) if module is None
                 else getattr(importlib.import_module(module, __name__), name))
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
