"""The option objects of the water-track stage: event search and estimates (:class:`EventOptions`)
and the ``adcpcal`` editing thresholds (:class:`EditOptions`), with the CODAS defaults.

The public functions keep their keyword signatures (``adcpkit.chain.calibration`` routes
parameters by inspecting them); their defaults are these classes' defaults, and their bodies
pass one option object on (:func:`options_from`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from adcpkit.stages.watertrack.schuler import SCHULER_DAMPING_HOURS
from adcpkit.stages.watertrack.windows import check_window

__all__ = ["EventOptions", "EditOptions", "options_from"]


@dataclass(frozen=True)
class EventOptions:
    """Event search and per-event estimates of :func:`~adcpkit.stages.watertrack.watertrack_events`
    (method notes §5.2–5.6; the package docstring). Checked when made (ValueError).

    Attributes
    ----------
    n_refs : int
        Ensembles in the window, odd (default 9 as [P10]; quick_adcp uses 7).
    i_ref : (int, int, int, int)
        0-based first/last ensemble of the before and after sets (default (1, 3, 6, 8), [P10]).
    up_thresh, down_thresh : float
        Speed increase (acceleration) and decrease (deceleration) across the jump that make an
        event, m/s (default 3).
    turn_speed : float
        Minimum before and after speed for a turn, m/s (default 2).
    turn_thresh : float
        Course change (relative to the water) that makes a turn, degrees (default 60).
    dtmax : float
        Largest spacing of ensemble ends inside a window, s (default 360).
    min_n_fixes : int or None
        Fewest ensemble-end positions in a window, count (default None: `n_refs`).
    steady_thresh : float or None
        Largest rms deviation of ``U_R`` about its set mean in either set, m/s (not in CODAS;
        default None: off).
    reference_bins : (int, int)
        Reference layer, 1-based inclusive bins (default 5–20 as [P10]).
    pg_min : float
        Percent-good threshold of the reference layer, percent (default 30).
    shift_range_s, shift_step_s : float
        Time-shift search grid ``−range..+range`` in ``step`` steps, s (default ±120 in 2.5).
    use_shifted_times : {"no", "yes"} or float
        Positions used in (5.1): at the ensemble ends ("no", default), shifted by each event's
        ``dt`` ("yes"), or by this many seconds.
    phase_prior_deg : float
        Prior phase, degrees counter-clockwise (default 0).
    var_scale : {"median", "none"} or complex
        Factor z_v applied to ``U_R`` in the window variance, dimensionless (default "median").
    max_fix_gap_s : float or None
        Longest fix interval to interpolate positions across, s (default None: `dtmax`).
    schuler_correction : "auto" or bool
        Predict the Schuler deflection of gyro-only phases: "auto" (default) when the cruise
        has no ``heading_correction``, True always, False never (CODAS).
    schuler_damping_hours : float
        e-folding time of the predicted Schuler oscillation, hours (default 1.5).
    common_bins : bool
        Each event's sets averaged over the bins good in all their ensembles (default True).
    depth_correction : bool
        Amplitudes referred to the nominal reference-layer centre (default True).
    lever_arm : "estimate", (float, float) or None
        Transducer lever arm from the GPS antenna in the events' GPS jumps, m (default
        "estimate").
    """

    n_refs: int = 9
    i_ref: tuple[int, int, int, int] = (1, 3, 6, 8)
    up_thresh: float = 3.0
    down_thresh: float = 3.0
    turn_speed: float = 2.0
    turn_thresh: float = 60.0
    dtmax: float = 360.0
    min_n_fixes: int | None = None
    steady_thresh: float | None = None
    reference_bins: tuple[int, int] = (5, 20)
    pg_min: float = 30.0
    shift_range_s: float = 120.0
    shift_step_s: float = 2.5
    use_shifted_times: Literal["no", "yes"] | float = "no"
    phase_prior_deg: float = 0.0
    var_scale: Literal["none", "median"] | complex = "median"
    max_fix_gap_s: float | None = None
    schuler_correction: Literal["auto"] | bool = "auto"
    schuler_damping_hours: float = SCHULER_DAMPING_HOURS
    common_bins: bool = True
    depth_correction: bool = True
    lever_arm: Literal["estimate"] | tuple[float, float] | None = "estimate"

    def __post_init__(self):
        check_window(self.n_refs, self.i_ref)
        use = self.use_shifted_times
        if isinstance(use, str):
            if use not in ("no", "yes"):
                raise ValueError(f"use_shifted_times must be 'no', 'yes' or seconds; found {use!r}")
        elif not np.isfinite(float(use)):
            raise ValueError(f"use_shifted_times must be finite seconds; found {use!r}")
        if self.shift_step_s <= 0 or self.shift_range_s < 0:
            raise ValueError(f"shift grid needs step > 0 and range >= 0 s; found step {self.shift_step_s!r}, "
                             f"range {self.shift_range_s!r}")
        if self.schuler_correction not in ("auto", True, False):
            raise ValueError(f"schuler_correction must be 'auto', True or False; found {self.schuler_correction!r}")
        if not (self.lever_arm is None or self.lever_arm == "estimate"
                or (not isinstance(self.lever_arm, str) and len(self.lever_arm) == 2)):
            raise ValueError(f"lever_arm must be 'estimate', (starboard_m, forward_m) or None; found {self.lever_arm!r}")
        if not (np.isfinite(self.schuler_damping_hours) and self.schuler_damping_hours > 0):
            raise ValueError(f"schuler_damping_hours must be a positive number of hours; found "
                             f"{self.schuler_damping_hours!r}")

    @property
    def sets(self) -> tuple[int, int, int, int]:
        """``(l0, l1, r0, r1)`` as ints."""
        return check_window(self.n_refs, self.i_ref)

    @property
    def fixes_needed(self) -> int:
        """Fewest ensemble-end positions in a window (`min_n_fixes`, default `n_refs`)."""
        return int(self.n_refs) if self.min_n_fixes is None else int(self.min_n_fixes)

    @property
    def fix_gap_s(self) -> float:
        """Longest fix interval to interpolate across, s (`max_fix_gap_s`, default `dtmax`)."""
        return float(self.dtmax if self.max_fix_gap_s is None else self.max_fix_gap_s)


@dataclass(frozen=True)
class EditOptions:
    """The ``adcpcal``/``Wtplot`` editing thresholds of
    :func:`~adcpkit.stages.watertrack.edit_points` (method notes §5.7).

    Attributes
    ----------
    clip_amp : float
        Half-width about the median amplitude, dimensionless (default 0.04).
    clip_ph : float
        Half-width about the median phase, degrees (default 3).
    clip_var : float
        Upper bound of ``mvar``, (m/s)² (default 0.05 as pycurrents; [P10] used 0.07).
    clip_dt : float
        Half-width about the median ``dt``, s (default 60).
    clip_u, clip_v : (float, float)
        Open bounds of ``du`` and ``dv``, m/s (default ±100: a no-op); stored as tuples.
    """

    clip_amp: float = 0.04
    clip_ph: float = 3.0
    clip_var: float = 0.05
    clip_dt: float = 60.0
    clip_u: tuple[float, float] = (-100.0, 100.0)
    clip_v: tuple[float, float] = (-100.0, 100.0)

    def __post_init__(self):
        object.__setattr__(self, "clip_u", tuple(self.clip_u))
        object.__setattr__(self, "clip_v", tuple(self.clip_v))


def options_from(cls, arguments: Mapping):
    """An option object of class `cls` from the entries of `arguments` (e.g. a function's
    ``locals()``) named as its fields; fields not among them keep their defaults."""
    return cls(**{f.name: arguments[f.name] for f in fields(cls) if f.name in arguments})
