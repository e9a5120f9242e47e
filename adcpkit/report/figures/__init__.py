"""Cruise-report figures, one module per stage.

Every figure function takes a result (or its Dataset), an optional ``fig`` (or ``ax``) and
returns the :class:`matplotlib.figure.Figure`; none computes anything beyond picking what to
draw. Axes are labelled "long name [units]"; time axes are decimal days with the UTC date
(ticks at midnights, or UTC clock times for periods shorter than a day and a half) on a
secondary axis along the top (:mod:`~adcpkit.report.figures.axes`).

Entry points
------------
- :func:`heading_correction_figure`: gyro − attitude heading per ensemble by source
  (notebook 01).
- :func:`bottomtrack_residuals_figure`: east/north fit residuals per segment and attitude
  sub-period, heading-corrected (top) and unrotated (bottom), [P10] Fig. 11 (notebook 02).
- :func:`fit_residuals_figure`: the residuals of one
  :class:`~adcpkit.stages.bottomtrack.DisplacementFit`.
- :func:`watertrack_points_figure`: amplitude and phase of every water-track point vs time,
  all and edited, with the edit windows; heading-corrected and unrotated, [P10] Fig. 12
  (notebook 03).
- :func:`watertrack_histograms_figure`: histograms of the edited phase, scale factor and dt,
  and dt vs time (CODAS ``wtcal2``).
- :func:`calibration_check_figure`: phase and amplitude estimates with their combination, and
  the check on the rotated cruise (notebook 04).
- :func:`calibration_by_depth_figure`, :func:`transducer_offset_figure`: beyond CODAS, A and φ
  by depth and the transducer offset from the GPS antenna (notebook 05).
- :func:`calibration_history_figure`: φ and A of one instrument across cruises, with the
  flagged jumps (:mod:`adcpkit.report.history`).

Modules
-------
- :mod:`~adcpkit.report.figures.axes`: report width, fonts, colours, labels, the date axis;
- :mod:`~adcpkit.report.figures.heading`, :mod:`~adcpkit.report.figures.bottomtrack`,
  :mod:`~adcpkit.report.figures.watertrack`, :mod:`~adcpkit.report.figures.calibration`,
  :mod:`~adcpkit.report.figures.offset`, :mod:`~adcpkit.report.figures.history`: the figures
  of each stage.

Angles are degrees counter-clockwise (gyro forward axis to transducer forward axis); the
amplitude A multiplies the measured velocity.
"""

from adcpkit.report.figures.axes import FONT, REPORT_WIDTH_IN, dday_label, label_from_attrs
from adcpkit.report.figures.bottomtrack import bottomtrack_residuals_figure, fit_residuals_figure
from adcpkit.report.figures.calibration import calibration_by_depth_figure, calibration_check_figure
from adcpkit.report.figures.heading import heading_correction_figure
from adcpkit.report.figures.history import calibration_history_figure
from adcpkit.report.figures.offset import transducer_offset_figure
from adcpkit.report.figures.watertrack import watertrack_histograms_figure, watertrack_points_figure

__all__ = ["heading_correction_figure", "bottomtrack_residuals_figure", "fit_residuals_figure",
           "watertrack_points_figure", "watertrack_histograms_figure", "calibration_check_figure",
           "calibration_by_depth_figure", "transducer_offset_figure", "calibration_history_figure",
           "label_from_attrs", "dday_label", "REPORT_WIDTH_IN", "FONT"]
