"""Bottom-track calibration: segments, the [P10] displacement fit, the CODAS Btplot estimator.

Stage 4 of the calibration chain (method notes §4, §8.2–8.3, §10.2). Entry points:

- :func:`bt_segments`: contiguous bottom-track segments after depth and speed editing (§4.1).
- :func:`fit_displacement`: the [P10] displacement (integrated) complex least-squares fit with
  intercept, eq. (4.3)–(4.5), with noise-model (GPS + BT random walk, the default), white,
  AR(1)-inflated or block-bootstrap standard errors; the velocity form (4.1)–(4.2) as an option.
- :func:`fit_btplot`: the CODAS ``Btplot`` compatibility estimator (§4.4): per-interval speed
  ratio and angle difference, two fixed passes of 2.5-σ editing, median/mean/std.
- :func:`bottomtrack_calibration`: all segments (and the attitude-only sub-periods of "mix"
  segments), rotated and unrotated, in a :class:`BottomTrackResult` whose ``table3()`` is the
  [P10] Table 3 and whose ``btcaluv_text()`` / ``edited_text()`` are the CODAS files.

Conventions, written once
-------------------------
``bt_u + i·bt_v`` is the **ship velocity over the ground** (earth coordinates, gyro heading, plus
whatever heading correction the cruise records). The fit returns ``z = A·e^{iφ}`` with
**navigation = z · bottom track** (truth over measured, the multiplier; pitfall 2); φ is in
degrees **counter-clockwise** from the gyro (keel) forward axis to the transducer forward axis
(pitfall 1). After an attitude heading correction φ is φ_transducer + β, relative to the antenna
array (pitfall 13). A BT sign error (RDI "bottom relative to ship") gives φ ≈ ±180° and is
reported with a :class:`~adcpkit.exceptions.CalibrationQualityWarning` (pitfall 4).

Where each step lives
---------------------
- :mod:`~adcpkit.stages.bottomtrack.segments`: the per-sonar BT depth range, the segments.
- :mod:`~adcpkit.stages.bottomtrack.prepared`: the cruise's arrays, computed once per call.
- :mod:`~adcpkit.stages.bottomtrack.integration`: the integrated BT displacement and the
  per-ensemble weights of a fit linear in the positions.
- :mod:`~adcpkit.stages.bottomtrack.displacement`: the displacement (and velocity) least squares
  of one period, its standard errors, :func:`fit_displacement`.
- :mod:`~adcpkit.stages.bottomtrack.noise`: the noise model (AR(1) GPS noise, the integrated-BT
  random walk, the GPS correlation time by REML pooled over the cruise, the small-sample dof).
- :mod:`~adcpkit.stages.bottomtrack.heading_drift`: a smooth heading drift projected out of the
  residuals before the noise level.
- :mod:`~adcpkit.stages.bottomtrack.btplot`: the CODAS Btplot estimator.
- :mod:`~adcpkit.stages.bottomtrack.result`: :class:`DisplacementFit`, :class:`SegmentFit`,
  :class:`BottomTrackResult`.
- :mod:`~adcpkit.stages.bottomtrack.calibration`: :func:`bottomtrack_calibration`, the driver.

Each module's docstring holds its design choices ([DERIVED], [ASSUMPTION]).
"""

from __future__ import annotations

from adcpkit.stages.bottomtrack import displacement, heading_drift, noise, segments
from adcpkit.stages.bottomtrack.btplot import BtplotResult, fit_btplot
from adcpkit.stages.bottomtrack.calibration import bottomtrack_calibration
from adcpkit.stages.bottomtrack.displacement import fit_displacement
from adcpkit.stages.bottomtrack.result import BottomTrackResult, DisplacementFit, SegmentFit
from adcpkit.stages.bottomtrack.segments import bt_depth_range, bt_segments

# The constants are defined and documented in their modules; bound here (the same objects) with
# a one-line summary so that this package's API page lists them as it did.

#: UHDAS per-sonar BT depth limits (min, max), m
#: (:data:`~adcpkit.stages.bottomtrack.segments.BT_DEPTH_RANGE`).
BT_DEPTH_RANGE = segments.BT_DEPTH_RANGE
#: The [P10] 40–450 m band, the fallback for unknown sonars, m
#: (:data:`~adcpkit.stages.bottomtrack.segments.DEFAULT_BT_DEPTH_RANGE`).
DEFAULT_BT_DEPTH_RANGE = segments.DEFAULT_BT_DEPTH_RANGE
#: Fewest residual degrees of freedom for an SE, ``2M − 4 − d``
#: (:data:`~adcpkit.stages.bottomtrack.displacement.MIN_SE_DOF`).
MIN_SE_DOF = displacement.MIN_SE_DOF
#: ``positions="auto"`` compares at the ensemble edges when the median fix interval is at most
#: this fraction of the median ensemble length
#: (:data:`~adcpkit.stages.bottomtrack.displacement.DENSE_FIX_FRACTION`).
DENSE_FIX_FRACTION = displacement.DENSE_FIX_FRACTION
#: Course change between consecutive BT ensembles, degrees, above which ``positions="fixes"``
#: warns of the turn bias (:data:`~adcpkit.stages.bottomtrack.displacement.TURN_WARNING_DEG`).
TURN_WARNING_DEG = displacement.TURN_WARNING_DEG
#: Smooth heading-drift terms projected out of the displacement residuals before the noise
#: level (:data:`~adcpkit.stages.bottomtrack.heading_drift.HEADING_DRIFT_TERMS`).
HEADING_DRIFT_TERMS = heading_drift.HEADING_DRIFT_TERMS
#: Significance level of the test that keeps the heading-drift projection
#: (:data:`~adcpkit.stages.bottomtrack.heading_drift.HEADING_DRIFT_ALPHA`).
HEADING_DRIFT_ALPHA = heading_drift.HEADING_DRIFT_ALPHA
#: Fewest effective degrees of freedom credited to a model SE
#: (:data:`~adcpkit.stages.bottomtrack.noise.MIN_EFFECTIVE_DOF`).
MIN_EFFECTIVE_DOF = noise.MIN_EFFECTIVE_DOF
#: The small-sample inflation of a model SE is applied below this effective dof
#: (:data:`~adcpkit.stages.bottomtrack.noise.INFLATE_BELOW_DOF`).
INFLATE_BELOW_DOF = noise.INFLATE_BELOW_DOF

__all__ = [
    "BT_DEPTH_RANGE",
    "DEFAULT_BT_DEPTH_RANGE",
    "bt_depth_range",
    "bt_segments",
    "DisplacementFit",
    "fit_displacement",
    "BtplotResult",
    "fit_btplot",
    "SegmentFit",
    "BottomTrackResult",
    "bottomtrack_calibration",
    "HEADING_DRIFT_TERMS",
    "TURN_WARNING_DEG",
    "MIN_SE_DOF",
    "DENSE_FIX_FRACTION",
    "HEADING_DRIFT_ALPHA",
    "MIN_EFFECTIVE_DOF",
    "INFLATE_BELOW_DOF",
]
