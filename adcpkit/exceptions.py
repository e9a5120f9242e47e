"""Errors and warnings raised by adcpkit.

Every domain error is a :class:`ValueError` subclass, so ``except ValueError`` keeps working for
callers that do not care about the detail. Messages say what was found and what to do.

Warnings are for input that is legal but suspicious; they are subclasses of
:class:`AdcpkitWarning` so that tests (and cautious users) can turn them into errors with one
filter.
"""

from __future__ import annotations

__all__ = [
    "AdcpkitError",
    "CruiseFormatError",
    "MissingVariableError",
    "TimeOrderError",
    "TimeSpanError",
    "UnitsError",
    "PositionError",
    "InsufficientDataError",
    "AdcpkitWarning",
    "CruiseQualityWarning",
    "CalibrationQualityWarning",
    "RunFolderWarning",
]


class AdcpkitError(ValueError):
    """Base class of adcpkit's domain errors."""


class CruiseFormatError(AdcpkitError):
    """A cruise Dataset does not follow the data model (docs/data-model.md)."""

    def __init__(self, message: str, variable: str | None = None):
        super().__init__(message)
        self.variable = variable


class MissingVariableError(CruiseFormatError):
    """A required variable, coordinate or attribute is absent."""


class TimeOrderError(CruiseFormatError):
    """Times are not strictly increasing (duplicates, reversals) or not datetime64."""


class TimeSpanError(TimeOrderError):
    """Times whose span or gaps are implausible for one cruise (a damaged clock, two cruises)."""


class UnitsError(CruiseFormatError):
    """Values look like they are in the wrong units (cm/s for m/s, radians for degrees)."""


class PositionError(CruiseFormatError):
    """Positions out of range, or longitude not unwrapped across the dateline."""


class InsufficientDataError(AdcpkitError):
    """Too little usable data for the requested calculation."""


class AdcpkitWarning(UserWarning):
    """Base class of adcpkit's warnings."""


class CruiseQualityWarning(AdcpkitWarning):
    """Input that is legal but suspicious (for example large gaps or implausible speeds)."""


class CalibrationQualityWarning(AdcpkitWarning):
    """A calibration result that can be computed but deserves a second look."""


class RunFolderWarning(AdcpkitWarning):
    """Something about a run folder worth a look (a stale lock of a run that died, broken)."""
