"""Cruise-report figures (adcpkit.report.figures), tested by inspecting what was drawn: axes, line and
patch data against the result's values, units in the labels, legends. One calibration of the
p10 sample (≈1 s) serves the module."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Rectangle
from numpy.testing import assert_allclose

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.core.timeutil import dday_from_time
from adcpkit.report import figures
from adcpkit.report.figures.axes import MidnightLocator, date_formatter
from adcpkit.report.figures.heading import MAX_POINTS


@pytest.fixture(scope="module")
def p10():
    ds = adcpkit.open_sample("p10")
    return ds, adcpkit.calibrate(ds)


def _lines(ax, label):
    return [ln for ln in ax.lines if ln.get_label() == label]


def _legend_texts(ax):
    leg = ax.get_legend()
    assert leg is not None, f"no legend on {ax}"
    return [t.get_text() for t in leg.get_texts()]


def _texts(ax):
    return "\n".join(t.get_text() for t in ax.texts)


def _span_y(ax):
    """(y0, y1) of the axhspan patches of an axes."""
    out = []
    for p in ax.patches:
        xy = np.asarray(p.get_xy()) if hasattr(p, "get_xy") and not isinstance(p, Rectangle) else None
        if isinstance(p, Rectangle):
            out.append((p.get_y(), p.get_y() + p.get_height()))
        elif xy is not None and xy.ndim == 2:
            out.append((xy[:, 1].min(), xy[:, 1].max()))
    return out


def _span_x(ax):
    out = []
    for p in ax.patches:
        if isinstance(p, Rectangle):
            out.append((p.get_x(), p.get_x() + p.get_width()))
        else:
            xy = np.asarray(p.get_xy())
            out.append((xy[:, 0].min(), xy[:, 0].max()))
    return out


# --------------------------------------------------------------------------------------------
# date axis
# --------------------------------------------------------------------------------------------

def test_midnight_locator_and_formatter():
    loc = MidnightLocator(6)
    long = loc.tick_values(283.3, 313.0)
    assert np.all(long == np.round(long)) and long.size >= 3  # midnights
    short = loc.tick_values(312.11, 312.16)
    assert short.size >= 2 and np.all((short >= 312.11) & (short <= 312.16))
    assert_allclose(short * 1440, np.round(short * 1440), atol=1e-6)  # round minutes
    fmt = date_formatter(1993)
    assert fmt(284.0) == "10-12"  # 1993-10-12 00:00 UTC
    assert fmt(284.5) == "12:00"


def test_heading_correction_figure(p10):
    ds, r = p10
    fig = figures.heading_correction_figure(r.heading)
    ax, ax2 = fig.axes
    hc = r.heading.to_xarray()
    att = hc["dh_source"].values == 0
    (ln,) = [ln for ln in ax.lines if ln.get_label().startswith("dh: attitude")]
    # thousands of points are thinned (every k-th, said in the label)
    k = int(np.ceil(att.sum() / MAX_POINTS))
    assert att.sum() > MAX_POINTS and f"1 in {k} of {att.sum()} shown" in ln.get_label()
    assert_allclose(ln.get_ydata(), hc["dh"].values[att][::k])
    assert all(line.get_xdata().size <= MAX_POINTS for line in ax.lines)
    # the legend: off the data (a figure legend above the axes), only series that are drawn
    assert ax.get_legend() is None and fig.legends
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(texts) == len(ax.lines)
    fig.canvas.draw()
    leg_box = fig.legends[0].get_window_extent()
    assert leg_box.y0 >= ax.get_window_extent().y1
    assert "[degree]" in ax.get_ylabel()
    assert "days since 1993-01-01" in ax2.get_xlabel()
    assert ax.child_axes, "no UTC date axis"
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.child_axes[0].get_xticklabels()]
    assert any(lab.startswith("10-") for lab in labels)


# --------------------------------------------------------------------------------------------
# bottom track
# --------------------------------------------------------------------------------------------

def test_bottomtrack_residuals_data_and_labels(p10):
    _, r = p10
    bt = r.bottomtrack
    numbers = sorted({f.segment for f in bt.fits})
    fig = figures.bottomtrack_residuals_figure(bt)
    assert isinstance(fig, matplotlib.figure.Figure)
    n = len(numbers)
    assert len(fig.axes) == 2 * n
    yearbase = 1993
    for c, number in enumerate(numbers):
        top, bottom = fig.axes[2 * c], fig.axes[2 * c + 1]
        seg = next(f for f in bt.fits if f.segment == number and f.kind == "segment")
        for ax, fit in ((top, seg.fit), (bottom, seg.fit_unrotated)):
            (east,) = _lines(ax, "east")
            (north,) = _lines(ax, "north")
            assert_allclose(east.get_xdata(), dday_from_time(fit.residuals["fix_time"].values, yearbase))
            assert_allclose(east.get_ydata(), fit.residuals["east_m"].values)
            assert_allclose(north.get_ydata(), fit.residuals["north_m"].values)
            # the rms as text, no legend with meaningless line keys
            assert ax.get_legend() is None
            assert f"rms {fit.rms_2d_m:.1f} m" in _texts(ax)
        att = [f for f in bt.fits if f.segment == number and f.kind == "attitude"]
        for a in att:
            (ae,) = _lines(top, "attitude part east")
            assert_allclose(ae.get_ydata(), a.fit.residuals["east_m"].values)
            assert f"att. {a.fit.rms_2d_m:.1f} m" in _texts(top)
            assert f"att. {a.fit_unrotated.rms_2d_m:.1f} m" in _texts(bottom)
            assert (a.start_dday, a.end_dday) in [tuple(np.round(s, 9)) for s in _span_x(top)] or any(
                np.allclose(s, (a.start_dday, a.end_dday)) for s in _span_x(top))
        assert f"segment {number}" in top.get_title()
    assert "[m]" in fig.axes[0].get_ylabel() and "heading-corrected" in fig.axes[0].get_ylabel()
    assert "no heading correction\n(gyro only)" in fig.axes[1].get_ylabel()
    assert not any("unrotated" in ax.get_ylabel() for ax in fig.axes)
    # both rows share the y scale, fitted to the residuals: 5 % below, 22 % above for the rms
    # text (not +200 m for residuals under 130 m)
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()
    ys = np.concatenate([np.asarray(ln.get_ydata(), float) for ax in fig.axes for ln in ax.lines])
    lo, hi = np.nanmin(ys), np.nanmax(ys)
    assert_allclose(fig.axes[0].get_ylim(), (lo - 0.05 * (hi - lo), hi + 0.22 * (hi - lo)))
    texts = [t.get_text() for t in fig.texts]
    assert any("days since 1993-01-01" in t for t in texts)
    assert any("no heading correction (gyro only): the same fits on the cruise with the gyro heading" in t
               for t in texts)
    assert fig.legends, "no figure legend"
    # regular UTC ticks: whole 10 minutes of the clock, the same on the top and bottom axes
    fig.canvas.draw()
    for c in range(n):
        top = fig.axes[2 * c]
        locs = np.asarray(top.get_xticks())
        assert locs.size >= 1
        minutes = locs * 1440
        assert_allclose(minutes, np.round(minutes / 10) * 10, atol=1e-6)
        for lab in top.child_axes[0].get_xticklabels():
            if lab.get_text():
                assert lab.get_text()[-1] == "0", lab.get_text()  # HH:M0, never 02:39


def test_bottomtrack_residuals_subset_track_and_errors(p10):
    ds, r = p10
    bt = r.bottomtrack
    fig = figures.bottomtrack_residuals_figure(bt, segments=[4], cruise=rotate(ds, dh=r.heading))
    assert len(fig.axes) == 3
    track = fig.axes[2]
    assert "[km]" in track.get_xlabel() and "[km]" in track.get_ylabel()
    (ln,) = _lines(track, "segment")
    assert ln.get_xdata()[0] == 0 and ln.get_ydata()[0] == 0
    fig.canvas.draw()
    with pytest.raises(ValueError, match="no bottom-track fit"):
        figures.bottomtrack_residuals_figure(bt, segments=[99])


def test_fit_residuals_into_given_axes(p10):
    _, r = p10
    fit = r.bottomtrack.fits[0].fit
    fig, ax = plt.subplots()
    out = figures.fit_residuals_figure(fit, yearbase=1993, ax=ax, label="x")
    assert out is fig
    assert [ln.get_label() for ln in ax.lines][:2] == ["x east", "x north"]


# --------------------------------------------------------------------------------------------
# water track
# --------------------------------------------------------------------------------------------

def _hlines(ax, label):
    return [ln.get_ydata()[0] for ln in ax.lines if ln.get_label() == label]


def test_watertrack_points_data(p10):
    """Points, window limits, median and mean drawn from the result; the numbers in each
    panel's title; one legend for the figure (not one per panel); the y axis fits the points
    (no grey band over the whole panel); plain words for the gyro-only phase mean."""
    from adcpkit.report.figures.watertrack import GYRO_SWING_NOTE, WINDOW_LABEL

    _, r = p10
    wt, wtu = r.watertrack, r.watertrack_unrotated
    fig = figures.watertrack_points_figure(wt, unrotated=wtu, selection=None)
    assert len(fig.axes) == 4
    for (ax_a, ax_p), res in ((fig.axes[:2], wt), (fig.axes[2:], wtu)):
        ev = res.events
        keep = ev["edited"].values
        for ax, var, clip, mean, se, fmt in ((ax_a, "amp", res.clip_amp, res.amplitude, res.amplitude_se, ".4f"),
                                             (ax_p, "ph", res.clip_ph, res.phase_deg, res.phase_se_deg, ".3f")):
            (edited,) = _lines(ax, f"edited (n = {res.n_used})")
            assert_allclose(edited.get_xdata(), ev["t"].values[keep])
            assert_allclose(edited.get_ydata(), ev[var].values[keep])
            (all_,) = [ln for ln in ax.lines if ln.get_label().startswith("all points")]
            y = ev[var].values[np.isfinite(ev[var].values)]
            assert all_.get_ydata().size == y.size
            assert all_.get_markerfacecolor() == "none"  # open symbols
            med = np.median(y)
            assert_allclose(sorted(_hlines(ax, WINDOW_LABEL)), (med - clip, med + clip))
            assert_allclose(_hlines(ax, "median"), [med])
            assert_allclose(_hlines(ax, "edited mean"), [mean])
            assert not ax.patches  # no band over the panel
            lo, hi = ax.get_ylim()  # the view holds every point and at most 1.5 x their range
            assert lo < y.min() and hi > y.max() and hi - lo <= 1.5 * 1.16 * (y.max() - y.min()) + 1e-12
            assert ax.get_legend() is None
            assert f"edited mean {mean:{fmt}} ± {se:{fmt}}" in ax.get_title(loc="left")
            assert f"edit window ± {clip:g}" in ax.get_title(loc="left")
        assert "[1]" in ax_a.get_ylabel() and "[degree]" in ax_p.get_ylabel()
        assert f"{res.n_used} of {res.n_total}" in ax_a.get_title(loc="left")
    assert fig.axes[2].get_title(loc="left").startswith("no heading correction (gyro only), ")
    assert GYRO_SWING_NOTE in fig.axes[3].get_title(loc="left") and "Schuler" not in fig.axes[3].get_title(loc="left")
    assert "days since 1993-01-01" in fig.axes[-1].get_xlabel()
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["all points", "kept by the editing", WINDOW_LABEL,
                                                          "median", "edited mean"]
    fig.canvas.draw()
    assert legend.get_window_extent().y1 <= fig.axes[-1].get_window_extent().y0  # below the panels
    for ax in fig.axes:  # nothing written over another axes' title
        assert ax.title.get_window_extent().x1 <= fig.bbox.x1 + 1
    top = fig.axes[0]
    assert top._left_title.get_window_extent().y0 >= top.child_axes[0].get_tightbbox().y1 - 1


def test_watertrack_points_single_result_does_not_mutate(p10):
    _, r = p10
    wt = r.watertrack.subset(source_max=1)
    before = wt.events.copy(deep=True)
    fig = figures.watertrack_points_figure(wt)
    assert len(fig.axes) == 2
    assert wt.events.identical(before)


def test_watertrack_histograms(p10):
    _, r = p10
    wt = r.watertrack
    fig = figures.watertrack_histograms_figure(wt, selection=None)
    ax_p, ax_a, ax_d, ax_t = fig.axes[:4]
    kept = wt.edited
    for ax in (ax_p, ax_a, ax_d):
        heights = [p.get_height() for p in ax.patches]
        assert sum(heights) == wt.n_used
        assert f"edited (n = {wt.n_used})" in _legend_texts(ax)
    sf = 100 * (kept["amp"].values - 1)
    left = min(p.get_x() for p in ax_a.patches)
    right = max(p.get_x() + p.get_width() for p in ax_a.patches)
    assert left <= sf.min() and right >= sf.max()
    assert "scale factor" in ax_a.get_xlabel() and "[%]" in ax_a.get_xlabel()
    assert "[degree]" in ax_p.get_xlabel() and "[s]" in ax_d.get_xlabel()
    (mean_line,) = [ln for ln in ax_a.lines if ln.get_label().startswith("mean")]
    assert_allclose(mean_line.get_xdata(), [100 * (wt.amplitude - 1)] * 2)
    # every mean with its standard error: dt's is std/sqrt(n) of the edited points
    dt = kept["dt"].values
    se_dt = np.std(dt, ddof=1) / np.sqrt(dt.size)
    (dt_label,) = [t for t in _legend_texts(ax_d) if t.startswith("mean")]
    assert dt_label == f"mean {wt.stats.loc['dt', 'mean']:.1f} ± {se_dt:.1f} s"
    assert all(" ± " in t for ax in (ax_p, ax_a) for t in _legend_texts(ax) if t.startswith("mean"))
    (edited,) = _lines(ax_t, f"edited (n = {wt.n_used})")
    assert_allclose(edited.get_xdata(), kept["t"].values)
    assert_allclose(edited.get_ydata(), kept["dt"].values)
    assert "[s]" in ax_t.get_ylabel() and "days since" in ax_t.get_xlabel()
    fig.canvas.draw()


def test_watertrack_figures_show_the_selection_the_result_uses(p10):
    """By default the figures show "no attitude gaps" (the points of the final calibration),
    say so in the title, and keep their legends off the data."""
    _, r = p10
    wt, wtu = r.watertrack, r.watertrack_unrotated
    used = wt.subset(source_max=1, warn=False)
    fig = figures.watertrack_points_figure(wt, unrotated=wtu)
    title = fig.axes[0].get_title(loc="left")
    assert "no attitude gaps" in title and f"{used.n_used} of {used.n_total}" in title
    assert _lines(fig.axes[0], f"edited (n = {used.n_used})")
    assert "all points" in fig.axes[2].get_title(loc="left")  # gyro only: no heading sources
    fig.canvas.draw()
    (legend,) = fig.legends  # one legend, off the data
    for ax in fig.axes:
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())
    fig = figures.watertrack_histograms_figure(wt)
    assert "no attitude gaps" in fig._suptitle.get_text()
    fig.canvas.draw()
    for ax in fig.axes[:4]:
        assert sum(p.get_height() for p in ax.patches) in (0, used.n_used)
        assert ax.get_legend().get_window_extent().y0 >= ax.get_window_extent().y1 - 1
    with pytest.raises(ValueError, match="selection"):
        figures.watertrack_points_figure(wt, selection="gaps")


# --------------------------------------------------------------------------------------------
# calibration check
# --------------------------------------------------------------------------------------------

def test_calibration_check(p10, tmp_path):
    _, r = p10
    fig = figures.calibration_check_figure(r)
    ax_p, ax_a, ax_c = fig.axes[:3]
    comb = r.combination
    labels = [t.get_text() for t in ax_p.get_yticklabels()]
    assert labels == [e.label for e in comb.estimates]
    # the estimate markers: one errorbar point per estimate, in label order (top to bottom)
    pts = [ln for ln in ax_p.lines if ln.get_marker() == "o"]
    assert_allclose([ln.get_xdata()[0] for ln in pts], [e.phase_deg for e in comb.estimates])
    # error bars: thick statistical and thin total (with the systematic floor)
    widths = []
    for coll in ax_p.collections:
        segs = coll.get_segments()
        widths += [abs(s[1][0] - s[0][0]) / 2 for s in segs]
    for e in comb.estimates:
        assert np.any(np.isclose(widths, e.se_deg))
        if e.systematic_deg > 0:
            assert np.any(np.isclose(widths, e.total_se_deg))
    (band,) = _span_x(ax_p)
    assert_allclose(band, (r.phase_deg - r.phase_se_deg, r.phase_deg + r.phase_se_deg))
    (plain,) = [ln for ln in ax_p.lines if ln.get_label().startswith("unweighted mean")]
    assert_allclose(plain.get_xdata(), [comb.plain_mean_deg] * 2)
    assert plain.get_label().endswith("(for comparison)")
    # where the final A comes from, said in the amplitude panel's title
    assert ax_a.get_title(loc="left").startswith("amplitude: final A from the water track\n(bottom track for "
                                                 "comparison only)")
    assert "[degree]" in ax_p.get_xlabel()
    texts = _legend_texts(ax_p)
    assert any("combined φ (weighted)" in t for t in texts) and "statistical SE" in texts
    # amplitudes: WT all, WT gyro only, every BT row
    a_labels = [t.get_text() for t in ax_a.get_yticklabels()]
    assert len(a_labels) == 2 + len(r.bottomtrack.fits)
    a_pts = [ln for ln in ax_a.lines if ln.get_marker() == "o"]
    used = r.watertrack.subset(source_max=1, warn=False)  # the selection of the final A
    assert a_labels[0] == "WT no attitude gaps" and used.amplitude == pytest.approx(r.amplitude)
    expect = [used.amplitude, r.watertrack_unrotated.amplitude] + [f.fit.amplitude for f in r.bottomtrack.fits]
    assert_allclose([ln.get_xdata()[0] for ln in a_pts], expect)
    assert "[1]" in ax_a.get_xlabel()
    # check: the point and the target
    (target,) = [ln for ln in ax_c.lines if ln.get_label().startswith("target")]
    assert (target.get_xdata()[0], target.get_ydata()[0]) == (0, 1)
    (chk,) = [ln for ln in ax_c.lines if ln.get_marker() == "o"]
    assert_allclose((chk.get_xdata()[0], chk.get_ydata()[0]), (r.check.phase_deg, r.check.amplitude))
    assert "[degree]" in ax_c.get_xlabel() and "[1]" in ax_c.get_ylabel()
    fig.savefig(tmp_path / "check.png", dpi=60)
    assert (tmp_path / "check.png").stat().st_size > 1000
    # the amplitude panel's two-line title stays clear of the check panel's
    assert ax_a._left_title.get_window_extent().x1 < ax_c._left_title.get_window_extent().x0


def test_calibration_check_total_se_for_every_estimate(p10):
    """A thin capped total-SE whisker for every phase and amplitude estimate (equal to the
    statistical SE when there is no systematic floor)."""
    _, r = p10
    fig = figures.calibration_check_figure(r)
    ax_p, ax_a = fig.axes[:2]
    for ax, n in ((ax_p, len(r.combination.estimates)), (ax_a, 2 + len(r.bottomtrack.fits))):
        capped = [c for c in ax.containers if c.lines[1]]  # errorbars drawn with caps
        assert len(capped) == n


def test_calibration_check_from_the_workbench_stage(tmp_path):
    """Stage 4's result has no WT/BT objects: the amplitude panel shows the recorded WT and BT
    estimates with their SEs (no empty 0-1 axis)."""
    from adcpkit.chain import workbench

    run = tmp_path / "run"
    workbench.stage_load_and_heading("sample:modern", run)
    workbench.stage_bottom_track(run)
    workbench.stage_water_track(run)
    st = workbench.stage_final_rotation(run)
    cal = st["calibration"]
    assert cal.watertrack is None and cal.bottomtrack is None
    est = cal.params["amplitude_estimates"]
    fig = figures.calibration_check_figure(cal)
    ax_a = fig.axes[1]
    a_pts = [ln for ln in ax_a.lines if ln.get_marker() == "o"]
    assert_allclose([ln.get_xdata()[0] for ln in a_pts], [e["amplitude"] for e in est])
    assert [t.get_text() for t in ax_a.get_yticklabels()] == [e["label"] for e in est]
    assert est[0]["label"].startswith("WT ") and any(e["label"].startswith("BT ") for e in est)
    lo, hi = ax_a.get_xlim()
    assert lo > 0.5 and hi - lo < 0.1
    # nothing to show: still no 0-1 axis
    fig = figures.calibration_check_figure(cal, amplitude_estimates=[])
    lo, hi = fig.axes[1].get_xlim()
    assert abs(0.5 * (lo + hi) - cal.amplitude) < 1e-9 and hi - lo < 0.1


def test_calibration_check_modern(modern_result):
    r = modern_result
    fig = figures.calibration_check_figure(r)
    assert len(fig.axes) >= 3
    fig.canvas.draw()


@pytest.fixture(scope="module")
def modern_result():
    return adcpkit.calibrate(adcpkit.open_sample("modern"))


def test_figures_are_report_width(p10):
    _, r = p10
    for fig in (figures.watertrack_points_figure(r.watertrack), figures.watertrack_histograms_figure(r.watertrack),
                figures.calibration_check_figure(r), figures.bottomtrack_residuals_figure(r.bottomtrack)):
        assert fig.get_figwidth() == pytest.approx(figures.REPORT_WIDTH_IN)


def test_write_png_rgb_same_pixels_as_matplotlib(tmp_path):
    """The report's PNG writer gives an RGB file of the pixels matplotlib's own RGBA PNG holds
    (an opaque figure), with its size, resolution and Software entry; a transparent figure is
    composited over white, as on a page."""
    from PIL import Image

    from adcpkit.report.figures.files import write_png

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [1, 0, 2], "r-", lw=2)
    ax.set_title("α, φ [deg]")
    box = fig.get_tightbbox(fig.canvas.get_renderer()).padded(0.1)
    # a box (raw pixels), "tight" (a PNG decoded), the whole figure
    for bbox in (box, "tight", None):
        fig.savefig(tmp_path / "ref.png", dpi=120, bbox_inches=bbox)
        out = write_png(fig, tmp_path / "ours.png", dpi=120, bbox_inches=bbox)
        ref, ours = Image.open(tmp_path / "ref.png"), Image.open(out)
        assert (ref.mode, ours.mode) == ("RGBA", "RGB")
        assert ours.size == ref.size
        ref_px = np.asarray(ref)
        assert (ref_px[..., 3] == 255).all()
        np.testing.assert_array_equal(np.asarray(ours), ref_px[..., :3])
        assert ours.info["Software"] == ref.info["Software"]
        assert_allclose(ours.info["dpi"], ref.info["dpi"])

    fig.patch.set_alpha(0.0)
    ax.patch.set_alpha(0.0)
    clear = np.asarray(Image.open(write_png(fig, tmp_path / "clear.png", dpi=120)))
    assert clear.shape[2] == 3
    assert (clear[0, 0] == 255).all()  # the transparent corner is white on the page
    plt.close(fig)
