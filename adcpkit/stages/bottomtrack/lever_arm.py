"""The GPS antenna's lever arm in a bottom-track fit (pitfall 17, issue 18 §3).

[DERIVED] The fixes are the antenna's positions, the bottom track the transducer's velocity.
With the transducer at ``dx`` m to starboard and ``dy`` m forward of the antenna (``r = dx +
i·dy``) and the ship heading h (clockwise from north), the antenna is at ``P_ADCP − r·e^{−ih}``
(east ``dx·cos h + dy·sin h``, north ``−dx·sin h + dy·cos h``, as
:func:`adcpkit.stages.offset.apply_transducer_offset`). On a straight run that is a constant
offset the start position absorbs; in a turn the fixes move against the integrated BT by
``r·(e^{−ih₁} − e^{−ih₂})``: 41 m for a 90° turn with a 29-m arm, against 3-m GPS noise. Left
in the residuals, that misfit was taken for correlated GPS noise (residual ρ 0.95, s 18 m on a
lawn-mower survey with 1-Hz fixes) and made the SEs 4 times too large (A and φ z-std 0.23 and
0.25, ``benchmarks/mc_bottomtrack.py --variants``), and it moves the estimate.

So the displacement fit can carry the arm: ``P_j = c + z·D_j + r·g_j + e_j`` with
``g_j = −e^{−i·h(t_j)}`` (:func:`lever_arm_column`; h the heading-corrected heading at the
position's time, :meth:`~adcpkit.stages.bottomtrack.prepared.PreparedCruise.headings_at`), one
more complex coefficient (two real parameters), solved jointly
(:func:`least_squares_with_lever_arm`). ``lever_arm="auto"`` (default) keeps the term when it is
identifiable (a heading range of at least :data:`MIN_HEADING_RANGE_DEG` over the period) and an
F test scaled for AR(1) noise finds it at :data:`LEVER_ARM_ALPHA` (:func:`lever_arm_is_significant`,
the test of the heading drift) and the arm is no longer than :data:`LEVER_ARM_MAX_M` (else it
warns and leaves it out); "fit" whenever identifiable; None never (fixes already moved to
the transducer, e.g. with ``calibrate(..., transducer_offset=...)``). The estimate's position
weights λ then come from the joint fit, so the noise model, the heading weights and the SEs
include what fitting the arm costs.
"""

from __future__ import annotations

import numpy as np

from adcpkit.stages.bottomtrack.heading_drift import drift_is_significant
from adcpkit.stages.bottomtrack.noise import rho_bias_corrected

__all__ = [
    "LEVER_ARM_ALPHA",
    "MIN_HEADING_RANGE_DEG",
    "LEVER_ARM_TERMS",
    "LEVER_ARM_MAX_M",
    "check_lever_arm_option",
    "lever_arm_column",
    "heading_range_deg",
    "least_squares_with_lever_arm",
    "lever_arm_is_significant",
]

#: Significance level of the F test that keeps the lever-arm term (``lever_arm="auto"``).
LEVER_ARM_ALPHA = 0.01

#: Smallest heading range over a period (degrees) for which the lever arm is fitted: below it
#: ``e^{−ih}`` is nearly constant and the arm is not separable from the start position.
MIN_HEADING_RANGE_DEG = 10.0

#: Real parameters of the lever-arm term (starboard and forward offsets).
LEVER_ARM_TERMS = 2

#: Longest lever arm ``lever_arm="auto"`` keeps, m: longer than any survey ship's antenna-to-
#: transducer distance. A longer fitted arm is something else that rotates with the heading in
#: turns: fixes lagging by a GPS clock offset move by ``u·dt`` along the ship's velocity (a 30-s
#: lag fitted as a 130-280 m arm on the p10 scenario of tests/test_calibration.py), or a heading
#: error in the turns.
LEVER_ARM_MAX_M = 100.0


def check_lever_arm_option(lever_arm) -> None:
    """ValueError unless `lever_arm` is "auto", "fit" or None."""
    if lever_arm not in ("auto", "fit", None):
        raise ValueError(f"lever_arm must be 'auto', 'fit' or None; found {lever_arm!r}")


def lever_arm_column(heading_deg: np.ndarray) -> np.ndarray:
    """``g = −e^{−ih}`` (complex, per metre of arm) at headings `heading_deg` (degrees clockwise
    from north): the antenna's position relative to the transducer is ``r·g``, r = starboard +
    i·forward offset of the transducer from the antenna (m; module docstring)."""
    return -np.exp(-1j * np.deg2rad(np.asarray(heading_deg, float)))


def heading_range_deg(heading_deg: np.ndarray) -> float:
    """Circular range of the headings, degrees (0 to 360): 360 minus the widest empty arc."""
    h = np.sort(np.mod(np.asarray(heading_deg, float)[np.isfinite(heading_deg)], 360.0))
    if h.size < 2:
        return 0.0
    gaps = np.diff(np.concatenate([h, [h[0] + 360.0]]))
    return float(360.0 - gaps.max())


def least_squares_with_lever_arm(D, g, P):
    """``P = c + z·D + r·g`` by complex least squares (`D` the integrated BT and `P` the positions,
    complex m; `g` the lever-arm column of :func:`lever_arm_column`): (z, c, r m, λ, S) with
    λ the position weights of ẑ (``ẑ = Σ λ_j P_j``, m⁻¹) and ``S = 1/Σ|λ_j|²`` (m², the
    ``Σ|D − D̄|²`` of the fit without the arm: the white-noise SE of A is s/√S)."""
    B = np.column_stack([np.ones(D.size), D, g])
    Q, R = np.linalg.qr(B)
    pinv = np.linalg.solve(R, Q.conj().T)  # rows: the weights of c, z and r on P
    c, z, r = pinv @ P
    lam = pinv[1]
    return complex(z), complex(c), complex(r), lam, float(1.0 / np.sum(np.abs(lam) ** 2))


def lever_arm_is_significant(r_without, r_with, M: int) -> bool:
    """Does the lever-arm term explain a significant part of the residuals? The F test of
    :func:`~adcpkit.stages.bottomtrack.heading_drift.drift_is_significant` (AR(1)-scaled,
    level :data:`LEVER_ARM_ALPHA`) on the residuals of M positions without (`r_without`) and
    with (`r_with`) the term."""
    return drift_is_significant(r_without, r_with, M, LEVER_ARM_TERMS, rho_bias_corrected(r_with, M),
                                alpha=LEVER_ARM_ALPHA)
