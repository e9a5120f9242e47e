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
"""

from . import simulate
from .calibration import CalibrationResult, calibrate
from ._version import __version__
from .io import open_cruise, read_nmea, read_pd0, read_vmdas, read_winriver, save_cruise
from .pings import average_pings
from .sample import open_sample, sample_path
from .schema import check_cruise

__all__ = ["__version__", "open_cruise", "save_cruise", "check_cruise", "open_sample",
           "sample_path", "simulate", "read_pd0", "read_nmea", "read_vmdas", "read_winriver", "calibrate", "CalibrationResult", "average_pings"]
