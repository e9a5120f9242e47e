"""Input and output: netCDF cruise files (instrument readers arrive with the readers issue)."""

from .netcdf import open_cruise, save_cruise

__all__ = ["open_cruise", "save_cruise"]
