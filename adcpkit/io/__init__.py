"""Input and output: netCDF cruise files, RDI PD0 (reader and writer), NMEA logs.

- :func:`open_cruise`, :func:`save_cruise`: the cruise data model on disk.
- :func:`read_pd0`, :func:`read_pd0_profiles`, :func:`scan_pd0`: TRDI PD0 binary files
  (WinRiver, VmDas ENR/ENS/ENX/STA/LTA, self-contained Workhorse files); the writer
  :func:`adcpkit.io.pd0.write_pd0`.
- :func:`read_nmea`: NMEA logs, one Dataset per sentence family.
- :func:`earth_from_beam`: beam to earth coordinates.
- :func:`read_vmdas`, :func:`read_winriver`: instrument files to a cruise Dataset (the steps
  they share in :mod:`adcpkit.io.assemble`).
- :func:`read_codas_nav`, :func:`read_codas_btm`, :func:`read_fix_file`, :func:`read_ens_hcorr`,
  :func:`read_codas_shortform`: an existing CODAS/UHDAS processing directory.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "open_cruise": "netcdf", "save_cruise": "netcdf",
    "read_pd0": "pd0", "read_pd0_profiles": "pd0", "scan_pd0": "pd0", "PD0Report": "pd0", "PD0FormatError": "pd0",
    "read_nmea": "nmea", "earth_from_beam": "transform", "read_vmdas": "vmdas", "read_winriver": "winriver",
    "read_codas_nav": "codas", "read_codas_btm": "codas", "read_fix_file": "codas", "read_ens_hcorr": "codas",
    "read_codas_shortform": "codas",
    "open_sample": "sample", "sample_path": "sample", "is_netcdf": "sniff",
    "resolve_input": "inputs", "raw_files": "inputs",
}, submodules=("netcdf", "pd0", "nmea", "transform", "vmdas", "winriver", "assemble", "codas", "sample",
               "sniff", "inputs", "files", "nmea_write", "raw_sample"))
