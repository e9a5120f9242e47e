"""Helpers shared by the modules of :mod:`adcpkit.chain`."""

from __future__ import annotations

import warnings

from adcpkit.exceptions import CalibrationQualityWarning

__all__ = ["add_note"]


def add_note(notes: list, message: str, *, warn: bool = True) -> None:
    """Append `message` to `notes` and, unless ``warn=False``, issue it as a
    :class:`~adcpkit.exceptions.CalibrationQualityWarning` (attributed to the caller's caller)."""
    notes.append(message)
    if warn:
        warnings.warn(message, CalibrationQualityWarning, stacklevel=3)
