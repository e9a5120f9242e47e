"""The data model and its geometry: what every stage of the method stands on.

- :mod:`~adcpkit.core.schema`: the cruise Dataset (variables, units, CF attributes, checks);
- :mod:`~adcpkit.core.timeutil`: UTC time against CODAS decimal days;
- :mod:`~adcpkit.core.geodesy`: WGS84 distances and displacements;
- :mod:`~adcpkit.core.navigation`: fixes, positions at ensemble times, ship velocity over ground;
- :mod:`~adcpkit.core.reflayer`: the reference-layer velocity;
- :mod:`~adcpkit.core.rotation`: the non-destructive A·e^{iφ} rotation;
- :mod:`~adcpkit.core.averaging`: ensembles averaged to a longer ensemble;
- :mod:`~adcpkit.core.missing`: missing complex velocities (NaN in both parts) and their means.

Nothing here imports a stage, the chain, the reports or the user interface.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "check_cruise": "schema", "with_cf_attrs": "schema", "cf_attrs": "schema", "with_dday": "schema",
    "append_history": "schema", "CONVENTIONS": "schema", "VARIABLES": "schema",
    "dday_from_time": "timeutil", "time_from_dday": "timeutil",
    "interval_displacement_m": "geodesy", "path_metres_from_lonlat": "geodesy", "offset_lonlat": "geodesy",
    "fixes_from_cruise": "navigation", "positions_at": "navigation", "displacement_m": "navigation",
    "ship_velocity_from_fixes": "navigation", "translate_fixes": "navigation",
    "reference_layer": "reflayer",
    "rotate": "rotation", "unrotate": "rotation", "rotation_applied": "rotation",
    "average_ensembles": "averaging",
    "COMPLEX_NAN": "missing", "complex_valid": "missing", "complex_missing": "missing",
    "complex_from_uv": "missing", "uv_missing": "missing", "complex_nanmean": "missing",
}, submodules=("schema", "timeutil", "geodesy", "navigation", "reflayer", "rotation", "averaging", "missing"))
