"""Figures of the final calibration (notebooks 04 and 05): the phase and amplitude estimates
with their combination and the check on the rotated cruise, and the calibration by depth.

Angles are degrees counter-clockwise (gyro forward axis to transducer forward axis); the
amplitude A multiplies the measured velocity.
"""

from __future__ import annotations

import matplotlib
import matplotlib.ticker as mticker
import numpy as np
import xarray as xr
from matplotlib.lines import Line2D

from adcpkit.report.figures.axes import EDITED_COLOR, FONT, WINDOW_COLOR, label_from_attrs, new_figure, style_axes
from adcpkit.report.figures.watertrack import select_for_figure

__all__ = ["calibration_check_figure", "calibration_by_depth_figure"]


def calibration_check_figure(result, *, amplitude_estimates=None, fig=None) -> matplotlib.figure.Figure:
    """The final calibration at a glance: phase estimates and their combination, amplitude
    estimates, and the check on the rotated cruise.

    Panels: (top) each phase estimate that entered the combination with its statistical SE
    (thick bar) and total SE including the systematic floor (thin bar with caps), the combined
    (inverse-variance weighted) value ± SE as a band and, for comparison, the unweighted mean
    of the estimates ([P10]'s choice) as a dotted line; (bottom left) amplitude estimates like
    the phases (statistical SE bar, total-SE whisker): water track (heading-corrected, and
    with no heading correction: gyro only) and every bottom-track row, with the final
    amplitude ± SE as a band, its source named in the title (the water track by default:
    bottom-track scale factors differ from the water track's by ~0.3-1 %, so they are shown,
    not combined); (bottom right) the water-track check on the rotated cruise, amplitude vs
    phase with their SEs, against the target (φ, A) = (0°, 1).

    Parameters
    ----------
    result : CalibrationResult
        From :func:`adcpkit.calibrate` or :func:`adcpkit.chain.workbench.stage_final_rotation`;
        amplitudes are dimensionless multipliers, phases degrees counter-clockwise.
    amplitude_estimates : sequence of mapping, keyword-only
        Rows of the amplitude panel, each with ``label``, ``amplitude`` and ``amplitude_se``
        (1). Default: ``result.params["amplitude_estimates"]`` when present (the workbench
        stage records them), else from the water- and bottom-track results in `result`.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new 6.5-in wide figure).

    Returns
    -------
    matplotlib.figure.Figure
        Axes in order: phase estimates, amplitude estimates, check.
    """
    comb = result.combination
    if comb is not None:
        estimates = list(comb.estimates)
        p_rows = ([e.label for e in estimates], [e.phase_deg for e in estimates],
                  [e.se_deg for e in estimates], [e.total_se_deg for e in estimates])
    else:
        p_rows = ([", ".join(result.phase_sources) or "phase"], [result.phase_deg], [result.phase_se_deg],
                  [None])
    a_rows = _amplitude_rows(result, amplitude_estimates)
    n_p = len(p_rows[1])
    n = max(n_p, len(a_rows), 2)
    fig = new_figure(fig, 1.5 + 0.25 * (n_p + n + 2))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.9, 1], height_ratios=[n_p + 1.8, n + 1.4],
                          hspace=0.5, wspace=0.08)
    ax_p = fig.add_subplot(gs[0, :])
    ax_a = fig.add_subplot(gs[1, 0])
    ax_c = fig.add_subplot(gs[1, 1])
    _phase_panel(ax_p, result, *p_rows)
    _amplitude_panel(ax_a, result, a_rows)
    _check_panel(ax_c, result.check)
    fig.subplots_adjust(left=0.26, right=0.88, top=0.95, bottom=0.08)
    return fig


def _phase_panel(ax, result, labels, values, ses, totals) -> None:
    """The phase estimates (statistical SE bar, total-SE whisker), the combined φ ± SE band, the
    plain mean, and the χ² test in the title."""
    comb = result.combination
    colors = ["tab:blue" if lab.startswith("WT") else "tab:red" for lab in labels]
    ax.axvspan(result.phase_deg - result.phase_se_deg, result.phase_deg + result.phase_se_deg,
               color="tab:green", alpha=0.2, lw=0,
               label=f"combined φ (weighted) = {result.phase_deg:.3f} ± {result.phase_se_deg:.3f}°")
    ax.axvline(result.phase_deg, color="tab:green", lw=1)
    if comb is not None and len(comb.estimates) > 1:
        ax.axvline(comb.plain_mean_deg, color="k", ls=":", lw=1,
                   label=f"unweighted mean {comb.plain_mean_deg:.3f}° (for comparison)")
    _errorbar_rows(ax, values, ses, totals, labels, colors, extra_rows=1.3)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="0.3", lw=2.2, label="statistical SE"),
                Line2D([], [], color="0.3", lw=0.8, marker="|", ms=6, label="total SE (with systematic floor)")]
    title = "phase estimates"
    if comb is not None and comb.dof > 0:
        title += (f" (χ² = {comb.chi2:.2f} on {comb.dof} dof, p = {comb.p_value:.2f}: "
                  f"{'consistent' if comb.consistent else 'INCONSISTENT'})")
    ax.set_title(title, fontsize=FONT["title"], loc="left", pad=3)
    ax.legend(handles=handles, fontsize=FONT["legend"], loc="upper center", ncol=2,
              borderaxespad=0.3, framealpha=0.85, handlelength=1.6, columnspacing=1.0)
    ax.set_xlabel("phase φ, counter-clockwise [degree]", fontsize=FONT["label"])
    style_axes(ax)


def _amplitude_source(result) -> str:
    """Where the final A comes from, in words, for the amplitude panel's title."""
    src = str(getattr(result, "amplitude_source", "") or "")
    if src.startswith("water track"):
        return "the water track\n(bottom track for comparison only)"
    if src:
        return src
    return "the water track"


def _amplitude_panel(ax, result, rows) -> None:
    """The amplitude estimates `rows` ((label, A, SE, colour)) and the final A ± SE band; the
    title says where the final A comes from."""
    ax.axvspan(result.amplitude - result.amplitude_se, result.amplitude + result.amplitude_se,
               color="tab:green", alpha=0.2, lw=0,
               label=f"final A = {result.amplitude:.4f} ± {result.amplitude_se:.4f}")
    ax.axvline(result.amplitude, color="tab:green", lw=1)
    if rows:
        _errorbar_rows(ax, [a for _, a, _, _ in rows], [se for _, _, se, _ in rows],
                       [None] * len(rows), [lab for lab, _, _, _ in rows],
                       [c for _, _, _, c in rows], extra_rows=0.8)
    else:
        # no estimates to show: the final value ± 4 SE, not an empty 0-1 axis
        ax.set_yticks([])
        half = 4 * result.amplitude_se if np.isfinite(result.amplitude_se) and result.amplitude_se > 0 else 0.01
        ax.set_xlim(result.amplitude - half, result.amplitude + half)
        ax.set_ylim(-0.6, 1.2)
    ax.set_xlabel("amplitude A [1]", fontsize=FONT["label"])
    ax.set_title(f"amplitude: final A from {_amplitude_source(result)}", fontsize=FONT["title"],
                 loc="left", pad=3)
    ax.legend(fontsize=FONT["legend"], loc="upper center", borderaxespad=0.3, framealpha=0.85)
    ax.xaxis.set_major_locator(mticker.MaxNLocator(4))
    style_axes(ax)


def _check_panel(ax, chk) -> None:
    """The water-track check on the rotated cruise (`chk`, a WaterTrackResult or None), A vs φ
    with their SEs, against the target (0°, 1)."""
    ax.plot([0], [1], "+", color="k", ms=12, mew=1.2, label="target (0°, 1)")
    if chk is not None:
        ax.errorbar(chk.phase_deg, chk.amplitude, xerr=chk.phase_se_deg, yerr=chk.amplitude_se,
                    fmt="o", color="tab:green", ms=4, capsize=3, elinewidth=1,
                    label=f"A = {chk.amplitude:.4f} ± {chk.amplitude_se:.4f}\n"
                          f"φ = {chk.phase_deg:.3f} ± {chk.phase_se_deg:.3f}°")
        sx = max(3 * chk.phase_se_deg, abs(chk.phase_deg) * 1.5, 0.05) if np.isfinite(chk.phase_se_deg) else 1
        sy = max(3 * chk.amplitude_se, abs(chk.amplitude - 1) * 1.5, 5e-4) if np.isfinite(chk.amplitude_se) else 0.01
        ax.set_xlim(-sx, sx)
        ax.set_ylim(1 - sy, 1 + 1.6 * sy)
        ax.set_title(f"check, rotated ({chk.n_used} of {chk.n_total})",
                     fontsize=FONT["title"], loc="left", pad=3)
    else:
        ax.set_title("check, rotated: none", fontsize=FONT["title"], loc="left", pad=3)
    ax.set_xlabel("phase φ [degree]", fontsize=FONT["label"])
    ax.set_ylabel("amplitude A [1]", fontsize=FONT["label"])
    ax.yaxis.set_label_position("right")
    ax.yaxis.tick_right()
    ax.yaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax.xaxis.set_major_locator(mticker.MaxNLocator(4))
    ax.legend(fontsize=FONT["legend"], loc="upper center", framealpha=0.8)
    style_axes(ax)


def _errorbar_rows(ax, values, ses, totals, labels, colors, *, extra_rows: float = 0.0):
    y = np.arange(len(values))[::-1]
    for yi, v, s, tot, c in zip(y, values, ses, totals, colors):
        # the total-SE whisker for every estimate (equal to the statistical SE without a floor)
        tot = s if tot is None or not np.isfinite(tot) else max(tot, s)
        if np.isfinite(tot):
            ax.errorbar(v, yi, xerr=tot, fmt="none", ecolor=c, elinewidth=0.8, capsize=3, alpha=0.7)
        ax.errorbar(v, yi, xerr=s, fmt="o", color=c, ms=4, elinewidth=2.2, capsize=0)
    # every whisker inside the axes, with room for its cap
    ends = [(v - w, v + w) for v, s, tot in zip(values, ses, totals)
            for w in [s if tot is None or not np.isfinite(tot) else max(tot, s)] if np.isfinite(v)]
    ends = [e for pair in ends for e in pair if np.isfinite(e)]
    if ends:
        lo, hi = min(ends), max(ends)
        pad = 0.06 * (hi - lo) if hi > lo else max(abs(lo) * 1e-4, 1e-6)
        x0, x1 = ax.get_xlim()
        ax.set_xlim(min(x0, lo - pad), max(x1, hi + pad))
    ax.set_yticks(y, labels, fontsize=FONT["tick"])
    ax.set_ylim(-0.6, len(values) - 0.4 + extra_rows)
    return y


def _amplitude_rows(result, amplitude_estimates):
    """(label, A, SE, colour) rows of the amplitude panel."""
    if amplitude_estimates is None:
        amplitude_estimates = (result.params or {}).get("amplitude_estimates")
    if amplitude_estimates is not None:
        rows = []
        for e in amplitude_estimates:
            lab = e["label"]
            rows.append((lab, float(e["amplitude"]), float(e["amplitude_se"]),
                         "tab:blue" if lab.startswith("WT") else "tab:red"))
        return rows
    rows = []
    if result.watertrack is not None:
        # the selection the final amplitude uses ("no attitude gaps" when there are sources)
        wt = select_for_figure(result.watertrack, "auto")
        name = "no attitude gaps" if wt is not result.watertrack else wt.selection
        rows.append(("WT " + name, wt.amplitude, wt.amplitude_se, "tab:blue"))
    if result.watertrack_unrotated is not None:
        u = result.watertrack_unrotated
        rows.append(("WT " + u.selection + ", gyro only", u.amplitude, u.amplitude_se, "tab:cyan"))
    if result.bottomtrack is not None:
        for f in result.bottomtrack.fits:
            name = (f"BT segment {f.segment} (attitude part)" if f.kind == "attitude"
                    else f"BT segment {f.segment} (dh {f.heading_source})")
            rows.append((name, f.fit.amplitude, f.fit.amplitude_se, "tab:red"))
    return rows


# --------------------------------------------------------------------------------------------
# calibration by depth
# --------------------------------------------------------------------------------------------

def calibration_by_depth_figure(by_depth: xr.Dataset, *, fig=None) -> matplotlib.figure.Figure:
    """A and φ against depth with ±1 SE bars, the reference layer shaded, the slope test in the
    title (the Dataset of :func:`adcpkit.stages.bydepth.calibrate_by_depth`).

    Parameters
    ----------
    by_depth : xarray.Dataset
        On ``depth`` with ``amplitude``, ``amplitude_se``, ``phase_deg``, ``phase_se_deg``.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default a new report-width one).
    """
    fig = new_figure(fig, 3.6)
    ax_a, ax_p = fig.subplots(1, 2, sharey=True)
    z = by_depth["depth"].values
    a = by_depth.attrs
    for ax, var, se, xl in ((ax_a, "amplitude", "amplitude_se", "amplitude A [1]"),
                            (ax_p, "phase_deg", "phase_se_deg", "phase φ [degree]")):
        ax.axhspan(a.get("reference_depth_top", np.nan), a.get("reference_depth_bottom", np.nan),
                   color=WINDOW_COLOR, zorder=0, label="reference layer")
        ax.errorbar(by_depth[var].values, z, xerr=by_depth[se].values, fmt="o", ms=3, lw=0.8,
                    color=EDITED_COLOR, capsize=2, label="layer ± 1 SE")
        ax.set_xlabel(xl, fontsize=FONT["label"])
        style_axes(ax)
    ax_a.invert_yaxis()
    ax_a.set_ylabel(label_from_attrs(by_depth["depth"], "depth [m]"), fontsize=FONT["label"])
    ax_a.xaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax_a.xaxis.set_major_locator(mticker.MaxNLocator(4))
    ax_a.legend(fontsize=FONT["legend"], loc="lower left", framealpha=0.8)
    s, sse = a.get("amplitude_slope_per_100m", np.nan), a.get("amplitude_slope_per_100m_se", np.nan)
    ps, pse = a.get("phase_slope_deg_per_100m", np.nan), a.get("phase_slope_deg_per_100m_se", np.nan)
    ax_a.set_title(f"slope {100 * s:+.3f} ± {100 * sse:.3f} %/100 m; χ² p = {a.get('p_amplitude', np.nan):.2g}",
                   fontsize=FONT["title"], loc="left", pad=3)
    ax_p.set_title(f"slope {ps:+.3f} ± {pse:.3f}°/100 m; χ² p = {a.get('p_phase', np.nan):.2g}",
                   fontsize=FONT["title"], loc="left", pad=3)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.9, bottom=0.14, wspace=0.08)
    return fig
