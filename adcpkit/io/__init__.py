"""Input and output: netCDF cruise files, RDI PD0 (reader and writer), NMEA logs.

- :func:`open_cruise`, :func:`save_cruise`: the cruise data model on disk.
- :func:`read_pd0`, :func:`read_pd0_profiles`, :func:`scan_pd0`: TRDI PD0 binary files
  (WinRiver, VmDas ENR/ENS/ENX/STA/LTA, self-contained Workhorse files).
- :func:`read_nmea`: NMEA logs, one Dataset per sentence family.
- :func:`earth_from_beam`: beam to earth coordinates.
- :func:`read_vmdas`, :func:`read_winriver`: instrument files to a cruise Dataset.
- :func:`read_codas_nav`, :func:`read_codas_btm`, :func:`read_fix_file`, :func:`read_ens_hcorr`,
  :func:`read_codas_shortform`: an existing CODAS/UHDAS processing directory.
"""

from adcpkit.io.codas import read_codas_btm, read_codas_nav, read_codas_shortform, read_ens_hcorr, read_fix_file
from adcpkit.io.netcdf import open_cruise, save_cruise
from adcpkit.io.nmea import read_nmea
from adcpkit.io.pd0 import PD0FormatError, PD0Report, read_pd0, read_pd0_profiles, scan_pd0
from adcpkit.io.transform import earth_from_beam
from adcpkit.io.vmdas import read_vmdas
from adcpkit.io.winriver import read_winriver

__all__ = ["open_cruise", "save_cruise", "read_pd0", "read_pd0_profiles", "scan_pd0", "PD0Report",
           "PD0FormatError", "read_nmea", "earth_from_beam", "read_vmdas", "read_winriver",
           "read_codas_nav", "read_codas_btm", "read_fix_file", "read_ens_hcorr", "read_codas_shortform"]
