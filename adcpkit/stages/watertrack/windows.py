"""Windows of ``n_refs`` contiguous ensembles: the before/after sets, their length-weighted means,
and the event search over every window at once (method notes §5.2–5.4; the package docstring's
"Window choice" and "[INFERRED] choices").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from adcpkit.stages.heading import wrap_deg

if TYPE_CHECKING:
    from adcpkit.stages.watertrack.options import EventOptions

__all__ = ["window_indices", "check_window", "SetMeans", "WindowSearch", "search_windows", "select_non_overlapping"]


def _is_window_length(n_refs) -> bool:
    return not (int(n_refs) != n_refs or n_refs < 5 or n_refs % 2 == 0)


def window_indices(n_refs: int) -> tuple[int, int, int, int]:
    """Default before/after set indices for a window of `n_refs` ensembles (quick_adcp rule).

    ``l0 = 1``, ``l1 = (n − 3)//2``, ``r0 = l1 + 3``, ``r1 = n − 1``: 9 → (1, 3, 6, 8) as [P10]
    ("9 ensembles, 1:3, 6:8"), 7 → (1, 2, 5, 6), 5 → (1, 1, 4, 4) (method notes §5.2).

    Parameters
    ----------
    n_refs : int
        Ensembles in the window, odd, >= 5.
    """
    if not _is_window_length(n_refs):
        raise ValueError(f"n_refs must be an odd integer >= 5; found {n_refs!r}")
    n = int(n_refs)
    l1 = (n - 3) // 2
    return (1, l1, l1 + 3, n - 1)


def check_window(n_refs: int, i_ref: Sequence[int]) -> tuple[int, int, int, int]:
    """The set indices ``(l0, l1, r0, r1)`` as ints, after checking them against `n_refs`.

    Parameters
    ----------
    n_refs : int
        Ensembles in the window, odd, >= 5 (the jump lies between (n−1)/2 and (n−1)/2 + 1).
    i_ref : (l0, l1, r0, r1)
        0-based first/last ensemble of the before and after sets; ensemble 0 supplies only a fix.

    Raises
    ------
    ValueError
        When `n_refs` is not an odd integer >= 5 or the sets do not lie on either side of the jump.
    """
    if not _is_window_length(n_refs):
        raise ValueError(f"n_refs must be an odd integer >= 5 (the jump lies between (n-1)/2 and "
                         f"(n-1)/2 + 1); found {n_refs!r}")
    if len(i_ref) != 4:
        raise ValueError(f"i_ref must be (l0, l1, r0, r1); found {i_ref!r}")
    l0, l1, r0, r1 = (int(i) for i in i_ref)
    jc = (n_refs - 1) // 2
    if not (1 <= l0 <= l1 <= jc < jc + 1 <= r0 <= r1 <= n_refs - 1):
        raise ValueError(f"i_ref {tuple(i_ref)} must satisfy 1 <= l0 <= l1 <= {jc} < r0 <= r1 <= "
                         f"{n_refs - 1} for n_refs = {n_refs} (0-based; ensemble 0 supplies only a fix)")
    return l0, l1, r0, r1


class SetMeans:
    """Length-weighted set means of a per-ensemble series, from cumulative sums (any windows at once).

    Parameters
    ----------
    values : numpy.ndarray
        The series on the ensembles (complex m/s for ``U_R``; any unit).
    length : numpy.ndarray
        Ensemble lengths, s (the weights).
    ok : numpy.ndarray of bool
        Ensembles that carry a value (the others weigh 0).
    """

    def __init__(self, values, length, ok):
        self.weight = np.r_[0.0, np.cumsum(np.where(ok, length, 0.0))]
        self.total = np.r_[0.0, np.cumsum(np.where(ok, values * length, 0.0))]
        self.count = np.r_[0, np.cumsum(ok)]

    def weights(self, starts, a: int, b: int) -> np.ndarray:
        """Summed length (s) of the ensembles with a value in the set ``a..b`` of each window."""
        return self.weight[starts + b + 1] - self.weight[starts + a]

    def __call__(self, starts, a: int, b: int) -> np.ndarray:
        """Mean over the set ``a..b`` (window indices) of the windows starting at `starts`; NaN
        unless every ensemble of the set carries a value."""
        s = self.total[starts + b + 1] - self.total[starts + a]
        ws = self.weights(starts, a, b)
        full = (self.count[starts + b + 1] - self.count[starts + a]) == (b - a + 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(full & (ws > 0), s / ws, np.nan)


@dataclass(frozen=True)
class WindowSearch:
    """Every window of the cruise, classified (one value per window start).

    Attributes
    ----------
    updn : numpy.ndarray of int8
        Event type: +1 acceleration, −1 deceleration, +2 right turn, −2 left turn, 0 none.
    nfix, nabs : numpy.ndarray of int
        Ensemble-end positions, and ensembles with a reference-layer velocity, in the window.
    before, after : numpy.ndarray of complex
        Set means of ``U_R``, m/s (east + i·north); NaN when a set is incomplete.
    speed_before, speed_after : numpy.ndarray
        ``|before|``, ``|after|``, m/s.
    course_change : numpy.ndarray
        Course change relative to the water, degrees clockwise, in (−180, 180].
    candidate : numpy.ndarray of bool
        Windows that pass every test (before the no-overlap rule).
    """

    updn: np.ndarray
    nfix: np.ndarray
    nabs: np.ndarray
    before: np.ndarray
    after: np.ndarray
    speed_before: np.ndarray
    speed_after: np.ndarray
    course_change: np.ndarray
    candidate: np.ndarray


def search_windows(t, UR, length, fix_ok, means: SetMeans, options: EventOptions) -> WindowSearch:
    """Classify every window of ``n_refs`` ensembles (cumulative sums and sliding windows).

    Parameters
    ----------
    t : numpy.ndarray
        Ensemble end times, s.
    UR : numpy.ndarray of complex
        Ship velocity relative to the reference layer, m/s (NaN where none).
    length : numpy.ndarray
        Ensemble lengths, s.
    fix_ok : numpy.ndarray of bool
        Ensembles with an end position.
    means : SetMeans
        Set means of `UR` (weights `length`, where finite).
    options : EventOptions
        Window, classification thresholds and ``steady_thresh``.
    """
    l0, l1, r0, r1 = options.sets
    n = int(options.n_refs)
    jc = (n - 1) // 2
    W = t.size - n + 1
    ur_ok = np.isfinite(UR)
    sw = np.lib.stride_tricks.sliding_window_view
    spacing = np.diff(t)
    gap_ok = sw(spacing, n - 1).max(axis=1) <= options.dtmax
    nfix = sw(fix_ok, n).sum(axis=1)
    nabs = sw(ur_ok, n).sum(axis=1)
    k0 = np.arange(W)
    need_fix = fix_ok[k0 + l0 - 1] & fix_ok[k0 + l1] & fix_ok[k0 + r0 - 1] & fix_ok[k0 + r1]

    Ub, Ua = means(k0, l0, l1), means(k0, r0, r1)
    sb, sa = np.abs(Ub), np.abs(Ua)
    cb = 90.0 - np.rad2deg(np.angle(Ub))
    ca = 90.0 - np.rad2deg(np.angle(Ua))
    dcourse = wrap_deg(ca - cb)
    with np.errstate(invalid="ignore"):
        updn = np.where(sa - sb > options.up_thresh, 1,
                        np.where(sb - sa > options.down_thresh, -1,
                                 np.where((sb >= options.turn_speed) & (sa >= options.turn_speed)
                                          & (np.abs(dcourse) > options.turn_thresh),
                                          np.where(dcourse > 0, 2, -2), 0))).astype(np.int8)
    step = np.abs(np.diff(UR))
    step = np.where(np.isfinite(step), step, -np.inf)
    jmax = sw(step, n - 2)[1:W + 1].argmax(axis=1) + 1  # steps j = 1..n-2 of each window
    centred = jmax == jc
    candidate = gap_ok & (nfix >= options.fixes_needed) & need_fix & np.isfinite(Ub) & np.isfinite(Ua) \
        & (updn != 0) & centred
    if options.steady_thresh is not None:
        dev2 = np.where(ur_ok, np.abs(UR) ** 2, 0.0) * length
        c2 = np.r_[0.0, np.cumsum(dev2)]

        def set_rms(a, b, mean):
            ws = means.weights(k0, a, b)
            with np.errstate(invalid="ignore", divide="ignore"):
                m2 = (c2[k0 + b + 1] - c2[k0 + a]) / ws
            return np.sqrt(np.maximum(m2 - np.abs(mean) ** 2, 0.0))

        candidate &= (set_rms(l0, l1, Ub) <= options.steady_thresh) & (set_rms(r0, r1, Ua) <= options.steady_thresh)
    return WindowSearch(updn=updn, nfix=nfix, nabs=nabs, before=Ub, after=Ua, speed_before=sb,
                        speed_after=sa, course_change=dcourse, candidate=candidate)


def select_non_overlapping(candidate: np.ndarray, n_refs: int) -> np.ndarray:
    """Start indices of the accepted events: greedy in time, the search jumps ahead `n_refs`
    ensembles after each (no overlapping events; the only loop of the event search)."""
    accepted = []
    next_free = -1
    for k in np.flatnonzero(candidate):
        if k >= next_free:
            accepted.append(k)
            next_free = k + n_refs
    return np.asarray(accepted, dtype=np.int64)
