"""Interactive editors (adcpkit.ui.widgets), driven headless by setting ``.value`` on the controls:
``.parameters`` and ``.statistics`` must follow what ``edit_points`` / ``subset`` /
``fit_displacement`` give for the same choices, and the inputs must stay untouched."""

from __future__ import annotations

import ipywidgets  # the notebook extra, installed by ./adcpkit.sh
import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.stages.bottomtrack import fit_displacement
from adcpkit.stages.watertrack import edit_points
from adcpkit.ui import widgets


@pytest.fixture(scope="module")
def p10():
    ds = adcpkit.open_sample("p10")
    return ds, adcpkit.calibrate(ds)


@pytest.fixture
def wt_editor(p10):
    _, r = p10
    return widgets.watertrack_editor(r.watertrack, unrotated=r.watertrack_unrotated, render=False)


# --------------------------------------------------------------------------------------------
# water track
# --------------------------------------------------------------------------------------------

def test_watertrack_editor_starts_at_the_result(p10, wt_editor):
    _, r = p10
    wt = r.watertrack
    ed = wt_editor
    assert isinstance(ed.widget, ipywidgets.VBox)
    s = ed.statistics
    assert (s["n_used"], s["n_total"]) == (wt.n_used, wt.n_total)
    assert_allclose([s["amplitude"], s["amplitude_se"], s["phase_deg"], s["phase_se_deg"]],
                    [wt.amplitude, wt.amplitude_se, wt.phase_deg, wt.phase_se_deg])
    assert s["unrotated"]["n_used"] == r.watertrack_unrotated.n_used
    p = ed.parameters
    assert p == {"clip_amp": wt.clip_amp, "clip_ph": wt.clip_ph, "clip_var": wt.clip_var,
                 "clip_dt": wt.clip_dt, "time_range": None, "source_max": None, "updn": None}
    snippet = yaml.safe_load(ed.yaml)["notebook_parameters"]["03_water_track"]
    assert snippet == {"clip_amp": wt.clip_amp, "clip_ph": wt.clip_ph, "clip_var": wt.clip_var,
                       "clip_dt": wt.clip_dt}


def test_watertrack_editor_thresholds_follow_edit_points(p10, wt_editor):
    _, r = p10
    wt, ed = r.watertrack, wt_editor
    events = wt.events.copy(deep=True)
    ed.controls["clip_var"].value = 0.03
    ed.controls["clip_amp"].value = 0.02
    keep = edit_points(wt.events, clip_amp=0.02, clip_ph=wt.clip_ph, clip_var=0.03, clip_dt=wt.clip_dt)
    s = ed.statistics
    assert s["n_used"] == keep.sum() < wt.n_used
    assert_allclose(s["amplitude"], wt.events["amp"].values[keep].mean())
    assert_allclose(s["phase_deg"], wt.events["ph"].values[keep].mean())
    # the SE of the mean: the scatter term, with the heading-correction term of the stage
    # (watertrack: hypot(scatter, phase_se_heading_deg)) for the points the editor keeps. The
    # scatter term written out here: events within 45 min of a cluster's first event share it,
    # SE² = G/(G−1)·Σ_c(Σ_c(x − x̄))²/N² times the t factor (G−1)/(G−3) (s²/N·(N−1)/(N−3)
    # when every event is its own cluster)
    x, t = wt.events["ph"].values[keep], wt.events["t"].values[keep]
    first, cluster = t[0], np.zeros(t.size, int)
    for i in range(1, t.size):
        new = (t[i] - first) * 86400.0 > 2700.0
        cluster[i] = cluster[i - 1] + new
        first = t[i] if new else first
    G, N = cluster[-1] + 1, x.size
    totals = np.bincount(cluster, weights=x - x.mean())
    se_scatter = np.sqrt(G / (G - 1) * np.sum(totals ** 2) / N ** 2 * (G - 1) / (G - 3))
    assert_allclose(s["phase_se_deg"], np.hypot(se_scatter, ed.result.phase_se_heading_deg))
    assert ed.parameters["clip_var"] == 0.03 and ed.parameters["clip_amp"] == 0.02
    assert yaml.safe_load(ed.yaml)["notebook_parameters"]["03_water_track"]["clip_var"] == 0.03
    # the given results are not modified
    assert wt.events.identical(events) and wt.n_used == int(events["edited"].sum())
    assert ed.n_updates == 3


def test_watertrack_editor_source_and_time_selection(p10, wt_editor):
    _, r = p10
    wt, ed = r.watertrack, wt_editor
    ed.controls["source_2"].value = False
    sub = wt.subset(source_max=1, warn=False)
    s = ed.statistics
    assert (s["n_used"], s["n_total"]) == (sub.n_used, sub.n_total)
    assert_allclose(s["phase_deg"], sub.phase_deg)
    assert ed.parameters["source_max"] == 1
    # unrotated points carry no heading source: the source boxes do not apply to them
    assert s["unrotated"]["n_total"] == r.watertrack_unrotated.n_total
    ed.controls["time_range"].value = (290.0, 300.0)
    t = wt.events["t"].values
    in_range = (t >= 290) & (t <= 300) & (wt.events["source_max"].values <= 1)
    assert ed.statistics["n_total"] == in_range.sum()
    assert ed.parameters["time_range"] == (290.0, 300.0)
    snippet = yaml.safe_load(ed.yaml)["notebook_parameters"]["03_water_track"]
    assert snippet["time_range"] == [290.0, 300.0] and snippet["source_max"] == 1
    # a source choice that is not "at most k"
    ed.controls["source_2"].value = True
    ed.controls["source_0"].value = False
    assert ed.parameters["source_max"] is None
    assert ed.parameters["heading_sources"] == [1, 2]


def test_watertrack_editor_event_types_and_empty_selection(p10, wt_editor):
    _, r = p10
    wt, ed = r.watertrack, wt_editor
    ed.controls["updn_2"].value = False
    ed.controls["updn_-2"].value = False
    sub = wt.subset(updn=[1, -1], warn=False)
    assert (ed.statistics["n_used"], ed.statistics["n_total"]) == (sub.n_used, sub.n_total)
    assert ed.parameters["updn"] == [1, -1]
    # nothing selected: no exception, no escaped warning, n_used = 0 with NaN estimates
    ed.controls["updn_1"].value = False
    ed.controls["updn_-1"].value = False
    s = ed.statistics
    assert s["n_used"] == 0 and np.isnan(s["amplitude"])
    assert "warning" in ed._stats_html.value


def test_watertrack_editor_renders_the_figure(p10):
    _, r = p10
    ed = widgets.watertrack_editor(r.watertrack, unrotated=r.watertrack_unrotated)
    assert ed._image.value[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(ed.figure.axes) == 4
    ed.controls["clip_ph"].value = 1.0
    (edited,) = [ln for ln in ed.figure.axes[1].lines if ln.get_label().startswith("edited (n")]
    assert edited.get_ydata().size == ed.statistics["n_used"]


# --------------------------------------------------------------------------------------------
# bottom track
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def corrected(p10):
    ds, r = p10
    return rotate(ds, dh=r.heading)


def test_bottomtrack_editor_segments_and_ranges(p10, corrected):
    _, r = p10
    bt = r.bottomtrack
    seg = {f.segment: f for f in bt.fits if f.kind == "segment"}
    att = {f.segment: f for f in bt.fits if f.kind == "attitude"}
    ed = widgets.bottomtrack_editor(corrected, bt, render=False)
    first = min(seg)
    s = ed.statistics
    assert_allclose([s["amplitude"], s["phase_deg"], s["rms_2d_m"]],
                    [seg[first].fit.amplitude, seg[first].fit.phase_deg, seg[first].fit.rms_2d_m])
    assert ed.parameters["segment"] == first
    # pick segment 4: the slider moves to its bounds and the fit is the Table 3 row
    ed.controls["segment"].value = 4
    sl = ed.controls["time_range"]
    assert_allclose((sl.min, sl.max), (seg[4].start_dday, seg[4].end_dday), atol=1e-6)
    assert_allclose(ed.statistics["phase_deg"], seg[4].fit.phase_deg)
    # narrow to the attitude-only sub-period: the fit is the attitude row
    sl.value = (att[4].start_dday, att[4].end_dday)
    s = ed.statistics
    assert_allclose([s["amplitude"], s["amplitude_se"], s["phase_deg"], s["phase_se_deg"]],
                    [att[4].fit.amplitude, att[4].fit.amplitude_se, att[4].fit.phase_deg,
                     att[4].fit.phase_se_deg])
    assert s["n_ensembles"] == att[4].n_ensembles
    direct = fit_displacement(corrected, sl.value)
    assert_allclose(s["phase_deg"], direct.phase_deg)
    p = ed.parameters
    assert p["segment"] == 4 and p["segments"][list(seg).index(4)] == p["time_range"]
    snippet = yaml.safe_load(ed.yaml)["notebook_parameters"]["02_bottom_track"]["segments"]
    assert len(snippet) == len(seg)
    assert_allclose(snippet[list(seg).index(4)], (att[4].start_dday, att[4].end_dday), atol=1e-6)
    # another segment keeps its own period, and returning keeps the narrowed one
    ed.controls["segment"].value = first
    assert_allclose(ed.statistics["phase_deg"], seg[first].fit.phase_deg)
    ed.controls["segment"].value = 4
    assert_allclose(ed.statistics["phase_deg"], att[4].fit.phase_deg)


def test_bottomtrack_editor_refuses_a_collapsed_period(p10, corrected):
    """Both handles together, or fewer than min_ensembles ensembles: refused with a visible
    message, the slider returns to the accepted period and the YAML never holds it."""
    _, r = p10
    ed = widgets.bottomtrack_editor(corrected, r.bottomtrack)
    assert ed._image.value[:4] == b"\x89PNG"
    sl = ed.controls["time_range"]
    whole, yaml_before = sl.value, ed.yaml
    fit_before = ed.fit
    t0 = sl.min
    sl.value = (t0, t0)
    assert "refused" in ed.refused and "empty" in ed.refused
    assert sl.value == whole and ed.yaml == yaml_before and ed.fit is fit_before
    assert "refused" in ed._refused_html.value
    # a few ensembles: fewer than the result's min_ensembles
    n_min = r.bottomtrack.thresholds["min_ensembles"]
    sl.value = (t0, t0 + 3 * ed._step(ed._rows[ed.controls["segment"].value]))
    assert f"min_ensembles={n_min}" in ed.refused or "cannot be fitted" in ed.refused
    assert sl.value == whole and ed.yaml == yaml_before
    # an acceptable period clears the message
    mid = 0.5 * (whole[0] + whole[1])
    sl.value = (whole[0], mid)
    assert ed.refused == "" and ed._refused_html.value == ""
    assert ed.parameters["time_range"][1] == pytest.approx(mid, abs=1e-5)
    assert ed.statistics["n_ensembles"] >= n_min


def test_watertrack_editor_layout_and_log_slider(p10, wt_editor):
    """clip_var is a log slider with its start value mid-travel; the controls sit in a grid
    and the YAML in its own scrolling, non-wrapping box."""
    _, r = p10
    ed = wt_editor
    cv = ed.controls["clip_var"]
    assert isinstance(cv, ipywidgets.FloatLogSlider)
    assert_allclose(np.log10(cv.value), 0.5 * (cv.min + cv.max))
    grid = ed.widget.children[1]
    assert isinstance(grid, ipywidgets.GridspecLayout)
    assert ed._yaml_html.layout.overflow == "auto" and "white-space: pre" in ed._yaml_html.value
    assert "heading-corrected points only" in str(
        [getattr(w, "value", "") for w in grid.children[-1].children])


def test_watertrack_editor_shows_each_warning_once(p10, wt_editor):
    """Both series raise the same warning when nothing is selected: it is listed once."""
    ed = wt_editor
    for k in widgets.EVENT_TYPES:
        ed.controls[f"updn_{k}"].value = False
    lines = [ln for ln in ed._stats_text().splitlines() if ln.startswith("warning:")]
    assert lines and len(lines) == len(set(lines))
    assert len(ed._warnings) == len(set(ed._warnings))
