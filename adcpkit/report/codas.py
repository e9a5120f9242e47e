"""CODAS-format text files rendered from the result objects (method notes §8).

The strings are those CODAS and pycurrents write, so that their readers and the scripts built
on them (``catbt.py``, ``Wtplot.get_data``) read adcpkit's output unchanged.

Heading correction (:class:`~adcpkit.stages.heading.HeadingCorrection`)
    :func:`ens_hcorr_text` (``cal/rotate/ens_hcorr.asc``), :func:`ang_text`
    (``cal/rotate/ens_hcorr.ang``).
Bottom track (:class:`~adcpkit.stages.bottomtrack.BottomTrackResult`)
    :func:`btcaluv_text` (the ``btcaluv.out`` block of ``Btplot``), :func:`btcal_edited_text`
    (``btcal_edited.txt``).
Water track (:class:`~adcpkit.stages.watertrack.WaterTrackResult`)
    :func:`cal_text` (the ``timslip`` ``.cal`` file), :func:`adcpcal_text` (the ``adcpcal.out``
    block of ``Wtplot``), :func:`wtcal_edited_text` (the points kept by the editing).
"""

from __future__ import annotations

import time as _time

import numpy as np

from adcpkit.stages.bottomtrack import BtplotResult
from adcpkit.stages.heading import SOURCE_ATTITUDE
from adcpkit.stages.watertrack import CAL_COLUMNS

__all__ = ["ens_hcorr_text", "ang_text", "btcaluv_text", "btcal_edited_text", "cal_text", "adcpcal_text",
           "wtcal_edited_text", "CAL_FORMAT"]

CAL_FORMAT = "%3d %12.6f %3d %3d %8.3f %8.3f %10.6f %10.6f %7.1f %9.5f %9.4f"
"""printf format of one line of a ``.cal`` file (the 11 columns of
:data:`adcpkit.stages.watertrack.CAL_COLUMNS`)."""


# --------------------------------------------------------------------------------------------
# heading correction
# --------------------------------------------------------------------------------------------

def ens_hcorr_text(hc) -> str:
    """CODAS ``cal/rotate/ens_hcorr.asc`` text (method notes §8.5), plus the source flag.

    ``#`` header lines, then one line per ensemble: ``dday mean_hdg last_hdg mean_dh std_dh
    num badflag source`` (decimal day of the ensemble end, days; gyro headings, degrees
    clockwise from north; dh and its std, degrees; accepted samples; badflag 1 where the
    ensemble's own attitude value was not used; source flag 0/1/2), in the UHDAS format
    ``'%10.7f  %7.2f  %7.2f  %5.2f  %3.2f  %5d %5d'`` followed by ``' %2d'``.

    Parameters
    ----------
    hc : HeadingCorrection
        From :func:`adcpkit.stages.heading.heading_correction`.
    """
    dday = hc.dh["dday"].values
    badflag = (hc.source.values != SOURCE_ATTITUDE).astype(int)
    head = [
        "# adcpkit heading correction: dh = gyro - accurate heading (degrees)",
        f"# yearbase {hc.yearbase}; input {hc.input}; qc {hc.qc}; "
        f"model {hc.model.name if hc.model else 'none'}",
        "# source flag: 0 attitude, 1 interpolated, 2 model, -1 none",
        "# dday mean_hdg last_hdg mean_dh std_dh num badflag source",
    ]
    rows = np.column_stack([dday, hc.heading_mean.values, hc.heading_last.values,
                            hc.dh.values, hc.dh_std.values])
    fmt = "%10.7f  %7.2f  %7.2f  %5.2f  %3.2f  %5d %5d %2d"
    body = [fmt % (r[0], r[1], r[2], r[3], r[4], n, b, s) for r, n, b, s in
            zip(rows, hc.n_samples.values, badflag, hc.source.values)]
    return "\n".join(head + body) + "\n"


def ang_text(hc) -> str:
    """CODAS ``cal/rotate/ens_hcorr.ang`` text: ``'%11.7f %7.2f'`` = dday (days), dh (degrees).

    Parameters
    ----------
    hc : HeadingCorrection
        From :func:`adcpkit.stages.heading.heading_correction`.
    """
    dday = hc.dh["dday"].values
    return "".join("%11.7f %7.2f\n" % (d, h) for d, h in zip(dday, hc.dh.values))


# --------------------------------------------------------------------------------------------
# bottom track (CODAS Btplot)
# --------------------------------------------------------------------------------------------

def _btplot_of(bt, segment):
    """The Btplot estimate of the whole span (`segment` None) or of one segment row; `bt`
    itself when it is one."""
    if isinstance(bt, BtplotResult):
        if segment is not None:
            raise ValueError("segment= needs a BottomTrackResult; a BtplotResult is one estimate already")
        return bt
    return bt.btplot_for(segment)


def btcaluv_text(bt, title: str | None = None, *, segment: int | None = None,
                 asctime: str | None = None) -> str:
    """The block CODAS ``Btplot`` appends to ``btcaluv.out`` (method notes §8.2), exact strings.

    Parameters
    ----------
    bt : BottomTrackResult or BtplotResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration` (or one Btplot estimate,
        :func:`adcpkit.stages.bottomtrack.fit_btplot`).
    title : str, optional
        Title line (default "ADCP bottomtrack calibration", the literal ``scripts/catbt.py``
        splits on; CODAS writes "<cruiseid> bottomtrack calibration").
    segment : int, keyword-only
        A segment number for a block over that segment only (default: the whole span).
    asctime : str, keyword-only
        The "Calculation done at" stamp (default ``time.asctime()`` now).

    Raises
    ------
    ValueError
        `segment` is not a segment of `bt` (or `bt` is a BtplotResult).
    InsufficientDataError
        The Btplot estimate could not be computed for the span asked for.
    """
    b = _btplot_of(bt, segment)
    title = "ADCP bottomtrack calibration" if title is None else title
    stamp = _time.asctime() if asctime is None else asctime
    return "".join([
        "%s\n" % (title,),
        "\nTime range %6.2f to %6.2f" % tuple(b.ddrange),
        "\n   Calculation done at %s" % (stamp,),
        "\n    step: %d" % (b.step,),
        "\n    min_depth: %3.0f   max_depth: %3.0f" % (b.min_depth, b.max_depth),
        "\n    min_speed: %4.1f m/s   max_sig: %4.1f std devs" % (b.min_speed, b.max_sig),
        "\n    max_gap: %5.2f minutes   tol_dt: %4.2f (fraction)" % (b.max_gap, b.tol_dt),
        "\nunedited: %d points" % (b.n_unedited,),
        "\nedited:   %d points, %3.1f min speed, %3.1f max dev" % (
            b.n_edited, b.min_speed, b.max_sig),
        "\n            median     mean      std",
        "\namplitude  %7.4f  %7.4f  %7.4f" % (
            b.amplitude_median, b.amplitude_mean, b.amplitude_std),
        "\nphase      %7.4f  %7.4f  %7.4f" % (
            b.phase_median_deg, b.phase_mean_deg, b.phase_std_deg),
        "\n\n",
    ])


def btcal_edited_text(bt, *, segment: int | None = None) -> str:
    """``btcal_edited.txt`` (method notes §8.3): a header and ``'%10.4f  %10.3f   %10.3f'``
    (dayuv, amplitude, phase) per Btplot interval, edited-out intervals as NaN.

    Parameters
    ----------
    bt : BottomTrackResult or BtplotResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration` (or one Btplot estimate,
        :func:`adcpkit.stages.bottomtrack.fit_btplot`).
    segment : int, keyword-only
        A segment number (default: the whole span).
    """
    b = _btplot_of(bt, segment)
    a = np.where(b.edited, b.amplitude, np.nan)
    p = np.where(b.edited, b.phase_deg, np.nan)
    lines = ["#decimal_day   amplitude     phase\n"]
    lines += ["%10.4f  %10.3f   %10.3f\n" % tup for tup in zip(b.dayuv, a, p)]
    return "".join(lines)


# --------------------------------------------------------------------------------------------
# water track (CODAS timslip / adcpcal, pycurrents Wtplot)
# --------------------------------------------------------------------------------------------

def cal_text(wt) -> str:
    """The CODAS ``.cal`` file: a ``#`` header and one line of the 11 columns per point,
    readable with ``np.loadtxt(..., dtype=WTPLOT_DTYPE, comments="#")`` (pycurrents
    ``Wtplot.get_data``) and :func:`adcpkit.stages.watertrack.events_from_cal`.

    Parameters
    ----------
    wt : WaterTrackResult
        From :func:`adcpkit.stages.watertrack.watertrack_calibration`: all its points, edited or
        not.
    """
    ev = wt.events
    lines = ["# adcpkit water-track calibration points (timslip .cal columns)",
             "# updn t nabs nfix du dv var mvar dt amp ph"]
    cols = [ev[c].values for c in CAL_COLUMNS]
    for row in zip(*cols):
        lines.append(CAL_FORMAT % row)
    return "\n".join(lines) + "\n"


def _describe(x):
    """(median, mean, std with N − 1) of `x`; NaN where undefined."""
    n = x.size
    if n == 0:
        return np.nan, np.nan, np.nan
    return float(np.median(x)), float(np.mean(x)), float(np.std(x, ddof=1)) if n > 1 else np.nan


def adcpcal_text(wt, title: str = " ADCP watertrack calibration", *, comment: str = "#",
                 when: str | None = None) -> str:
    """The 20-line ``adcpcal.out`` block of pycurrents ``Wtplot`` (method notes §8.4).

    Parameters
    ----------
    wt : WaterTrackResult
        From :func:`adcpkit.stages.watertrack.watertrack_calibration`.
    title : str
        First line, written verbatim (default " ADCP watertrack calibration", with the
        leading space that parsers expect).
    comment : str, keyword-only
        Comment character of the second line (``'#' + comment``; default "#").
    when : str, keyword-only
        Text after "Calculation done at" (default ``time.asctime()``).

    Returns
    -------
    str
        Exactly 20 lines (the last empty), amplitude at line index 12, phase at 13. The phase
        statistics are of the phases the result's estimates use (``wt.phases_used``:
        Schuler-corrected on a gyro-only cruise).
    """
    ev = wt.events
    kept = wt.edited
    t_all = ev["t"].values
    trange = (t_all[0], t_all[-1]) if t_all.size else (np.nan, np.nan)
    when = _time.asctime() if when is None else when
    out = [title,
           "#" + comment,
           " Time range %6.2f to %6.2f" % trange,
           "   Calculation done at %s" % when,
           "   delta-u min = %6.2f, max = %6.2f" % tuple(wt.clip_u),
           "   delta-v min = %6.2f, max = %6.2f" % tuple(wt.clip_v),
           "   clip_amp = %4.2f,  clip_ph = %4.1f" % (wt.clip_amp, wt.clip_ph),
           "   clip_dt = %4.0f,  clip_var = %5.3f" % (wt.clip_dt, wt.clip_var),
           "Number of edited points: %3.0f out of %3.0f" % (wt.n_used, wt.n_total),
           "   amp   = %6.4f  + %6.4f (t - %5.1f)" % (wt.amplitude_intercept,
                                                      wt.amplitude_slope_per_day, wt.t_mean),
           "   phase = %6.2f  + %6.4f (t - %5.1f)" % (wt.phase_intercept_deg,
                                                      wt.phase_slope_per_day, wt.t_mean),
           "            median     mean      std"]
    labels = {"amp": "amplitude", "ph": "phase", "dt": "nav - pc", "var": "var",
              "mvar": "min var", "du": "delta-u", "dv": "delta-v"}
    for name, lab in labels.items():
        med, mean, std = _describe(wt.phases_used(kept) if name == "ph" else kept[name].values)
        out.append("%-10s %7.4f  %7.4f  %7.4f" % (lab, med, mean, std))
    out.append("")
    return "\n".join(out) + "\n"


def wtcal_edited_text(wt) -> str:
    """The edited (kept) points, ``'%10.4f  %10.3f   %10.3f'`` (t, amp, ph), with a header.

    Unlike pycurrents' ``wtcal_edited.txt`` (which holds all unedited points), this holds only
    the points kept by the editing; the phases are those the estimates use (Schuler-corrected
    on a gyro-only cruise, said in the header).

    Parameters
    ----------
    wt : WaterTrackResult
        From :func:`adcpkit.stages.watertrack.watertrack_calibration`.
    """
    kept = wt.edited
    lines = ["#decimal_day   amplitude     phase   (points kept by the editing"
             + ("; phase Schuler-corrected)" if wt.schuler_corrected else ")")]
    for row in zip(kept["t"].values, kept["amp"].values, wt.phases_used(kept)):
        lines.append("%10.4f  %10.3f   %10.3f" % row)
    return "\n".join(lines) + "\n"
