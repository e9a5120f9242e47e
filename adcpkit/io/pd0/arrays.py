"""One profile of a PD0 file as plain numpy arrays: :class:`ProfileArrays`, what
:func:`~adcpkit.io.pd0.read.read_pd0_arrays` returns.

The same variables, coordinates and attributes as the Dataset of
:func:`~adcpkit.io.pd0.read_pd0`, before they are wrapped in xarray objects: for readers that
take a few arrays of each file (``adcpkit.stages.pings``) and need not pay for a Dataset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ProfileArrays"]


@dataclass
class ProfileArrays:
    """The decoded variables of one profile.

    Attributes
    ----------
    variables : dict
        ``name -> (dims, values, attrs)`` of the data variables (dims a tuple of names).
    coords : dict
        ``name -> (dims, values, attrs)`` of the coordinates (``time``, ``depth_cell``,
        ``beam``, ``cell_distance``).
    attrs : dict
        The attributes of the Dataset (configuration and report counts).
    """

    variables: dict
    coords: dict
    attrs: dict

    def __contains__(self, name: str) -> bool:
        return name in self.variables or name in self.coords

    def _entry(self, name: str) -> tuple:
        got = self.variables.get(name)
        return got if got is not None else self.coords[name]

    def values(self, name: str) -> np.ndarray:
        """The array of variable or coordinate `name` (shared, not a copy)."""
        return self._entry(name)[1]

    def dims(self, name: str) -> tuple:
        """The dimension names of variable or coordinate `name`."""
        d = self._entry(name)[0]
        return (d,) if isinstance(d, str) else tuple(d)

    @property
    def sizes(self) -> dict:
        """Dimension name -> length, from the coordinates."""
        return {name: int(np.shape(v)[0]) for name, (d, v, _) in self.coords.items() if d == name}
