"""Interactive editors for JupyterLab (ipywidgets): choose editing parameters, see the effect,
copy the values into a batch run.

Entry points
------------
- :func:`watertrack_editor`: sliders for the ``adcpcal`` editing limits (``clip_amp``,
  ``clip_ph``, ``clip_var``, ``clip_dt``), a decimal-day range and event-type and
  heading-source check boxes; re-edits the existing points with
  :func:`adcpkit.stages.watertrack.watertrack_statistics` (no event search is repeated) and redraws
  :func:`adcpkit.report.figures.watertrack_points_figure`.
- :func:`bottomtrack_editor`: a segment picker and a decimal-day range inside the segment;
  refits with :func:`adcpkit.stages.bottomtrack.fit_displacement` and draws the residuals.

The editors only *choose* parameters. They never change the results they were given, nor
anything a headless (papermill) run computes: a batch run uses its parameters cell alone. Each
editor shows a YAML snippet (``notebook_parameters: {...}``) to paste into the run
configuration, and exposes ``.parameters`` and ``.statistics`` so that tests (and users) can
drive it by setting ``.value`` on its ``.controls``.

Figures are drawn on a :class:`matplotlib.figure.Figure` that is not registered with pyplot
and shown as a PNG in an :class:`ipywidgets.Image`, so the editors work with any matplotlib
backend (inline, ipympl, Agg) and leave no pyplot figures behind. The PNG is rendered at
``pixel_ratio`` (default 2) times the displayed size, so it stays sharp on high-density screens.

Every part of an editor carries a CSS class (``adcpkit-wt-*``, ``adcpkit-bt-*``) so that a
browser test can find it.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import yaml

try:  # ipywidgets is an optional dependency (the notebook extra)
    import ipywidgets as _w
except ImportError as _err:  # pragma: no cover - exercised only without ipywidgets
    _w = None
    _IMPORT_ERROR = _err

from matplotlib.figure import Figure

from adcpkit.exceptions import InsufficientDataError
from adcpkit.report.figures.axes import (
    FONT,
    REPORT_WIDTH_IN,
    DdayFormatter,
    MidnightLocator,
    add_date_axis,
    dday_label,
    yearbase_from_fit,
)
from adcpkit.report.figures.bottomtrack import fit_residuals_figure
from adcpkit.report.figures.watertrack import watertrack_points_figure
from adcpkit.stages.bottomtrack import fit_displacement
from adcpkit.stages.watertrack import watertrack_statistics

__all__ = ["watertrack_editor", "bottomtrack_editor", "WaterTrackEditor", "BottomTrackEditor"]

EVENT_TYPES = {1: "acceleration (+1)", -1: "deceleration (−1)", 2: "right turn (+2)", -2: "left turn (−2)"}
SOURCES = {0: "attitude (0)", 1: "interpolated (1)", 2: "model (2)", -1: "unknown (−1)"}
_DPI = 80  # displayed pixels per figure inch
PIXEL_RATIO = 2.0  # rendered pixels per displayed pixel (device pixel ratio of a HiDPI screen)
_BOX = ("white-space: pre; font-family: var(--jp-code-font-family, monospace); "
        "font-size: 11px; line-height: 1.3; margin: 0")


def _require_widgets():
    if _w is None:  # pragma: no cover
        raise ImportError("the adcpkit editors need ipywidgets (pip install 'adcpkit[notebook]' "
                          f"or pip install ipywidgets); import failed: {_IMPORT_ERROR}")


def _png(fig: Figure, pixel_ratio: float = PIXEL_RATIO) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI * pixel_ratio)
    return buf.getvalue()


def _image(fig: Figure, css: str):
    """An Image shown at the figure's size in CSS pixels (the PNG holds pixel_ratio times more)."""
    w = int(round(fig.get_figwidth() * _DPI))
    img = _w.Image(format="png", layout=_w.Layout(width=f"{w}px", max_width="100%", height="auto"))
    img.add_class(css)
    return img


# readouts take the width their text needs (the default fixed width clips a range readout)
_CSS = """<style>
.adcpkit-editor .widget-readout { min-width: max-content; width: auto; overflow: visible; }
.adcpkit-editor .widget-inline-hbox .widget-readout { flex: 0 0 auto; }
.adcpkit-editor .widget-slider { min-width: 0; }
</style>"""


def _style_widget():
    return _w.HTML(_CSS, layout=_w.Layout(height="0px", margin="0", overflow="hidden"))


def _box(css: str, *, max_height: str | None = None, border: bool = False):
    """An HTML readout that never wraps or clips: long lines scroll sideways, tall text scrolls."""
    lay = dict(overflow="auto", width="auto", max_width="100%")
    if max_height:
        lay["max_height"] = max_height
    if border:
        lay["border"] = "1px solid var(--jp-border-color2, #ccc)"
        lay["padding"] = "2px 4px"
    h = _w.HTML(layout=_w.Layout(**lay))
    h.add_class(css)
    return h


def _r(x: float, nd: int = 6) -> float:
    """A float rounded for display and YAML (no 0.30000000000000004)."""
    return float(round(float(x), nd))


class _Dumper(yaml.SafeDumper):
    """Block style, except lists of numbers (``[t0, t1]``), which stay on one line."""


def _represent_list(dumper, data):
    flow = all(isinstance(v, (int, float, str)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def _yaml_snippet(notebook: str, params: dict, comments: list[str] = ()) -> str:
    text = yaml.dump({"notebook_parameters": {notebook: params}}, Dumper=_Dumper, sort_keys=False,
                     default_flow_style=False, allow_unicode=True, width=1000)
    return "".join(f"# {c}\n" for c in comments) + text


def _pre(text: str, color: str | None = None) -> str:
    import html

    style = _BOX + (f"; color: {color}" if color else "")
    return f"<pre style='{style}'>{html.escape(text)}</pre>"


# --------------------------------------------------------------------------------------------
# water track
# --------------------------------------------------------------------------------------------

class WaterTrackEditor:
    """Interactive water-track editing (returned by :func:`watertrack_editor`).

    Attributes
    ----------
    widget : ipywidgets.VBox
        The editor; display it (it is also the cell's rich repr).
    controls : dict of str to ipywidgets.Widget
        ``clip_amp``, ``clip_ph``, ``clip_dt`` (FloatSlider), ``clip_var`` (FloatLogSlider,
        three decades with the start value mid-travel), ``time_range``
        (FloatRangeSlider, decimal days), ``updn_<type>`` and ``source_<flag>`` (Checkbox).
    result : WaterTrackResult
        The current edit of the given points (a new result; the input is not modified).
    result_unrotated : WaterTrackResult or None
        The same edit of the unrotated points.
    figure : matplotlib.figure.Figure
        The current :func:`adcpkit.report.figures.watertrack_points_figure` figure.
    n_updates : int
        Number of re-edits so far (1 after construction).
    """

    def __init__(self, wt, *, unrotated=None, render: bool = True,
                 pixel_ratio: float = PIXEL_RATIO):
        _require_widgets()
        self._wt, self._wt_u = wt, unrotated
        self._events = wt.events.drop_vars("edited", errors="ignore")
        self._events_u = (unrotated.events.drop_vars("edited", errors="ignore")
                          if unrotated is not None else None)
        self._clip_uv = dict(clip_u=tuple(wt.clip_u), clip_v=tuple(wt.clip_v))
        self._render, self._pixel_ratio = render, pixel_ratio
        self.n_updates = 0
        self._warnings: list[str] = []
        self.figure = Figure(figsize=(REPORT_WIDTH_IN, 6.3 if unrotated is not None else 3.6))
        style = {"description_width": "120px"}
        common = dict(continuous_update=False, style=style)
        t = self._events["t"].values
        t_all = np.concatenate([t, self._events_u["t"].values]) if self._events_u is not None else t
        t_lo = float(np.floor(np.nanmin(t_all) * 100) / 100) if t_all.size else 0.0
        t_hi = float(np.ceil(np.nanmax(t_all) * 100) / 100) if t_all.size else 1.0
        t_hi = max(t_hi, t_lo + 0.01)
        self._t_bounds = (t_lo, t_hi)
        # clip_var spans 1.5 decades either side of the start value: the default sits mid-travel
        var_exp = float(np.log10(wt.clip_var)) if wt.clip_var > 0 else -1.3
        c = {
            "clip_amp": _w.FloatSlider(value=wt.clip_amp, min=0.002, max=max(0.2, wt.clip_amp),
                                       step=0.001, readout_format=".3f",
                                       description="clip_amp [1]", layout=_w.Layout(width="auto"),
                                       **common),
            "clip_ph": _w.FloatSlider(value=wt.clip_ph, min=0.1, max=max(15.0, wt.clip_ph),
                                      step=0.1, readout_format=".1f",
                                      description="clip_ph [°]", layout=_w.Layout(width="auto"),
                                       **common),
            "clip_var": _w.FloatLogSlider(value=wt.clip_var, base=10, min=var_exp - 1.5,
                                          max=var_exp + 1.5, step=0.05, readout_format=".3g",
                                          description="clip_var [(m/s)²]", layout=_w.Layout(width="auto"),
                                       **common),
            "clip_dt": _w.FloatSlider(value=wt.clip_dt, min=1.0, max=max(300.0, wt.clip_dt),
                                      step=1.0, readout_format=".0f",
                                      description="clip_dt [s]", layout=_w.Layout(width="auto"),
                                       **common),
            "time_range": _w.FloatRangeSlider(value=(t_lo, t_hi), min=t_lo, max=t_hi, step=0.01,
                                              readout_format=".2f",
                                              description="time range [dday]", layout=_w.Layout(width="auto"),
                                       **common),
        }
        for k, name in EVENT_TYPES.items():
            c[f"updn_{k}"] = _w.Checkbox(value=True, description=name, indent=False,
                                         layout=_w.Layout(width="auto"))
        present = sorted(set(int(s) for s in np.unique(self._events["source_max"].values)))
        self._sources = present
        for k in present:
            c[f"source_{k}"] = _w.Checkbox(value=True, description=SOURCES.get(k, str(k)),
                                           indent=False, layout=_w.Layout(width="auto"))
        for k, ctl in c.items():
            ctl.add_class(f"adcpkit-wt-{k.replace('_-', '_m')}")
        self.controls = c
        self._image = _image(self.figure, "adcpkit-wt-figure")
        self._stats_html = _box("adcpkit-wt-stats")
        self._yaml_html = _box("adcpkit-wt-yaml", max_height="170px", border=True)
        src_label = ("heading source (worst in window; heading-corrected points only — the "
                     "unrotated points have none):" if unrotated is not None
                     else "heading source (worst in window):")
        types = _w.HBox([c[f"updn_{k}"] for k in EVENT_TYPES],
                        layout=_w.Layout(flex_flow="row wrap", grid_gap="0 16px"))
        sources = _w.HBox([c[f"source_{k}"] for k in present],
                          layout=_w.Layout(flex_flow="row wrap", grid_gap="0 16px"))
        # the controls in a grid: sliders left, the YAML (own scrolling box) right, boxes below
        grid = _w.GridspecLayout(7, 12, width="auto", grid_gap="2px 12px", align_items="center")
        for i, k in enumerate(("clip_amp", "clip_ph", "clip_var", "clip_dt", "time_range")):
            grid[i, :7] = c[k]
        grid[:5, 7:] = _w.VBox([_w.HTML("<b>batch-run parameters</b> (YAML)"), self._yaml_html],
                               layout=_w.Layout(width="auto", overflow="hidden"))
        grid[5, :] = _w.HBox([_w.HTML("event types:", layout=_w.Layout(width="124px", flex="none")),
                              types], layout=_w.Layout(width="auto"))
        grid[6, :] = _w.HBox([_w.HTML(src_label, layout=_w.Layout(width="auto", flex="none")),
                              sources], layout=_w.Layout(width="auto", flex_flow="row wrap"))
        grid.layout.grid_template_rows = "repeat(7, auto)"  # rows as tall as their content
        self.widget = _w.VBox([_style_widget(), grid, self._stats_html, self._image],
                              layout=_w.Layout(width="auto"))
        self.widget.add_class("adcpkit-wt-editor")
        self.widget.add_class("adcpkit-editor")
        for ctl in c.values():
            ctl.observe(self._on_change, names="value")
        self.update()

    # ---- state
    def _selection(self, events, *, use_sources: bool) -> np.ndarray:
        c = self.controls
        keep = np.isin(events["updn"].values, [k for k in EVENT_TYPES if c[f"updn_{k}"].value])
        t0, t1 = c["time_range"].value
        t = events["t"].values
        if (t0, t1) != self._t_bounds:
            keep &= (t >= t0) & (t <= t1)
        if use_sources:
            keep &= np.isin(events["source_max"].values,
                            [k for k in self._sources if c[f"source_{k}"].value])
        return np.flatnonzero(keep)

    @property
    def parameters(self) -> dict:
        """The current choices as keyword arguments of
        :func:`adcpkit.stages.watertrack.watertrack_calibration` (plus ``updn`` and, when the source
        choice is not of the form "at most k", ``heading_sources``): ``clip_amp`` (1),
        ``clip_ph`` (degrees), ``clip_var`` ((m/s)²), ``clip_dt`` (s), ``time_range``
        ((t0, t1) decimal days or None), ``source_max`` (int or None), ``updn`` (list or None)."""
        c = self.controls
        p = {k: _r(c[k].value) for k in ("clip_amp", "clip_ph", "clip_var", "clip_dt")}
        t0, t1 = c["time_range"].value
        p["time_range"] = None if (t0, t1) == self._t_bounds else (_r(t0, 4), _r(t1, 4))
        chosen = [k for k in self._sources if c[f"source_{k}"].value]
        p["source_max"] = None
        if chosen != self._sources:
            k = max(chosen) if chosen else -2
            if chosen == [s for s in self._sources if s <= k]:
                p["source_max"] = int(k)
            else:
                p["heading_sources"] = [int(s) for s in chosen]
        types = [k for k in EVENT_TYPES if c[f"updn_{k}"].value]
        p["updn"] = None if len(types) == len(EVENT_TYPES) else types
        return p

    @property
    def statistics(self) -> dict:
        """The current edit: ``n_used``, ``n_total``, ``amplitude``, ``amplitude_se``,
        ``amplitude_std`` (1), ``phase_deg``, ``phase_se_deg``, ``phase_std_deg`` (degrees
        counter-clockwise), medians, ``dt_median_s`` (s); ``unrotated`` holds the same for the
        unrotated points when given."""
        out = _wt_stats(self.result)
        if self.result_unrotated is not None:
            out["unrotated"] = _wt_stats(self.result_unrotated)
        return out

    @property
    def yaml(self) -> str:
        """The YAML snippet to paste into a batch-run configuration."""
        p = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.parameters.items()
             if v is not None}
        comments = []
        if "updn" in p or "heading_sources" in p:
            comments.append("updn / heading_sources: selections before editing (WaterTrackResult.subset)")
        return _yaml_snippet("03_water_track", p, comments)

    # ---- updates
    def _on_change(self, change):
        self.update()

    def update(self) -> None:
        """Re-edit the points with the current controls and redraw (cheap: no event search)."""
        clips = {k: float(self.controls[k].value) for k in ("clip_amp", "clip_ph", "clip_var", "clip_dt")}
        label = self._label()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.result = watertrack_statistics(
                self._events.isel(event=self._selection(self._events, use_sources=True)),
                **clips, **self._clip_uv, selection=label)
            self.result_unrotated = None
            if self._events_u is not None:
                known = (self._events_u["source_max"].values >= 0).any()
                self.result_unrotated = watertrack_statistics(
                    self._events_u.isel(event=self._selection(self._events_u, use_sources=known)),
                    **clips, **self._clip_uv, selection=label)
        # each distinct warning once (the two series often raise the same one)
        self._warnings = list(dict.fromkeys(str(w.message) for w in caught))
        self.n_updates += 1
        self._stats_html.value = _pre(self._stats_text())
        self._yaml_html.value = _pre(self.yaml)
        if self._render:
            self.figure.clear()
            watertrack_points_figure(self.result, unrotated=self.result_unrotated, selection=None,
                                     fig=self.figure)
            self._image.value = _png(self.figure, self._pixel_ratio)

    def _label(self) -> str:
        p = self.parameters
        parts = []
        if p["source_max"] is not None:
            parts.append(f"source <= {p['source_max']}")
        if p.get("heading_sources") is not None:
            parts.append(f"source in {p['heading_sources']}")
        if p["updn"] is not None:
            parts.append(f"updn in {p['updn']}")
        if p["time_range"] is not None:
            parts.append(f"t in [{p['time_range'][0]:.2f}, {p['time_range'][1]:.2f}]")
        return ", ".join(parts) if parts else "all points"

    def _stats_text(self) -> str:
        lines = []
        for name, r in (("heading-corrected" if self.result_unrotated is not None else "edited",
                         self.result), ("unrotated", self.result_unrotated)):
            if r is None:
                continue
            lines.append(f"{name}: {r.n_used} of {r.n_total} points kept ({r.selection})")
            lines.append(
                f"    A = {r.amplitude:.4f} ± {r.amplitude_se:.4f} (std {r.amplitude_std:.4f})   "
                f"φ = {r.phase_deg:.3f} ± {r.phase_se_deg:.3f}° (std {r.phase_std_deg:.3f}°)   "
                f"median dt {r.dt_median_s:.1f} s")
        lines += [f"warning: {m}" for m in self._warnings]
        return "\n".join(lines)

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)


def _wt_stats(r) -> dict:
    names = ("n_used", "n_total", "amplitude", "amplitude_se", "amplitude_std", "amplitude_median",
             "phase_deg", "phase_se_deg", "phase_std_deg", "phase_median_deg", "dt_median_s")
    return {k: getattr(r, k) for k in names}


def watertrack_editor(wt, *, unrotated=None, render: bool = True,
                      pixel_ratio: float = PIXEL_RATIO) -> WaterTrackEditor:
    """An interactive editor of the water-track editing limits and point selection.

    On every change the points of `wt` (and `unrotated`) are selected by event type, heading
    source and time and re-edited with :func:`adcpkit.stages.watertrack.watertrack_statistics` (the
    events are not searched again); the figure, the statistics and the YAML snippet follow.

    Parameters
    ----------
    wt : WaterTrackResult
        Water-track result (normally on the heading-corrected cruise, all points); its
        thresholds are the sliders' start values. Not modified.
    unrotated : WaterTrackResult, keyword-only
        The result on the cruise without heading correction, edited alike (its points carry no
        heading source, so the source check boxes do not apply to it; their label says so).
    render : bool, keyword-only
        Draw the figure (default True; False skips the PNG rendering, e.g. in tests).
    pixel_ratio : float, keyword-only
        Rendered PNG pixels per displayed pixel (default 2: sharp on HiDPI screens).

    Returns
    -------
    WaterTrackEditor
        ``.widget`` to display, ``.controls``, ``.parameters``, ``.statistics``, ``.yaml``,
        ``.result``.

    Examples
    --------
    >>> ed = watertrack_editor(result.watertrack, unrotated=result.watertrack_unrotated)  # doctest: +SKIP
    >>> ed.controls["clip_var"].value = 0.07  # doctest: +SKIP
    >>> ed.statistics["n_used"], ed.parameters["clip_var"]  # doctest: +SKIP
    """
    return WaterTrackEditor(wt, unrotated=unrotated, render=render, pixel_ratio=pixel_ratio)


# --------------------------------------------------------------------------------------------
# bottom track
# --------------------------------------------------------------------------------------------

class BottomTrackEditor:
    """Interactive choice of bottom-track fit periods (returned by :func:`bottomtrack_editor`).

    A period is accepted only when it can be fitted: a range that collapses (both handles
    together), holds fewer than ``min_ensembles`` ensembles (the threshold of the given result)
    or cannot be fitted is refused with a visible message, the slider returns to the last
    accepted period and the YAML keeps it, so the editor never offers a period the batch stage
    would have to drop.

    Attributes
    ----------
    widget : ipywidgets.VBox
        The editor.
    controls : dict of str to ipywidgets.Widget
        ``segment`` (Dropdown of segment numbers) and ``time_range`` (FloatRangeSlider,
        decimal days, within the segment).
    fit : DisplacementFit
        The refit of the current (accepted) period.
    message : str
        Warnings the last refit raised ("" otherwise).
    refused : str
        Why the last period asked for was refused ("" when it was accepted).
    figure : matplotlib.figure.Figure
        Residuals of the current fit.
    n_updates : int
        Number of refits so far.
    """

    def __init__(self, cruise, bt, *, render: bool = True, pixel_ratio: float = PIXEL_RATIO):
        _require_widgets()
        self._cruise, self._bt, self._render = cruise, bt, render
        self._pixel_ratio = pixel_ratio
        self.n_updates = 0
        self.fit, self.message, self.refused = None, "", ""
        th = bt.thresholds
        self._fit_kw = dict(method=th.get("method", "displacement"), se=th.get("se", "ar1"),
                            reject_sigma=th.get("reject_sigma"), min_fixes=th.get("min_fixes", 5),
                            max_fix_gap_s=th.get("max_fix_gap_s", 360.0),
                            gps_tau_s=th.get("gps_tau_s"), bt_walk_m2_s=th.get("bt_walk_m2_s"),
                            bt_walk_var_ln=th.get("bt_walk_var_ln"), lever_arm=th.get("lever_arm", "auto"))
        self._min_ensembles = int(th.get("min_ensembles", 10))
        self._rows = {}
        for f in bt.fits:
            if f.kind == "segment":
                self._rows[f.segment] = f
        if not self._rows:
            raise InsufficientDataError("the bottom-track result has no segment rows to edit")
        self._yearbase = yearbase_from_fit(next(iter(self._rows.values())))
        # chosen period per segment (default: the whole segment) and its fit
        self._periods = {n: (_r(f.start_dday), _r(f.end_dday)) for n, f in self._rows.items()}
        self._fits = {}
        options = [(f"segment {n}: dday {f.start_dday:.4f}–{f.end_dday:.4f}, "
                    f"{f.n_ensembles} ensembles, dh {f.heading_source}", n) for n, f in self._rows.items()]
        first = next(iter(self._rows))
        f0 = self._rows[first]
        style = {"description_width": "120px"}
        self.controls = {
            "segment": _w.Dropdown(options=options, value=first, description="segment",
                                   style=style, layout=_w.Layout(width="auto", max_width="640px")),
            "time_range": _w.FloatRangeSlider(
                value=self._periods[first], min=self._periods[first][0], max=self._periods[first][1],
                step=self._step(f0), readout_format=".4f", continuous_update=False,
                description="time range [dday]", style=style,
                layout=_w.Layout(width="auto", max_width="640px")),
        }
        self.controls["segment"].add_class("adcpkit-bt-segment")
        self.controls["time_range"].add_class("adcpkit-bt-time_range")
        self.figure = Figure(figsize=(REPORT_WIDTH_IN, 2.8))
        self._image = _image(self.figure, "adcpkit-bt-figure")
        self._stats_html = _box("adcpkit-bt-stats")
        self._refused_html = _box("adcpkit-bt-refused")
        self._yaml_html = _box("adcpkit-bt-yaml", max_height="170px", border=True)
        self.widget = _w.VBox([_style_widget(), self.controls["segment"], self.controls["time_range"],
                               self._refused_html, self._stats_html,
                               _w.HTML("<b>batch-run parameters</b> (YAML)"), self._yaml_html,
                               self._image], layout=_w.Layout(width="auto"))
        self.widget.add_class("adcpkit-bt-editor")
        self.widget.add_class("adcpkit-editor")
        self._updating = False
        self.controls["segment"].observe(self._on_segment, names="value")
        self.controls["time_range"].observe(self._on_range, names="value")
        self.update()

    @staticmethod
    def _step(f) -> float:
        return max(_r(f.ensemble_seconds / 86400.0), 1e-5)

    def _set_slider(self, period, lo=None, hi=None, step=None):
        sl = self.controls["time_range"]
        self._updating = True
        try:
            with sl.hold_trait_notifications():
                if lo is not None:
                    # widen first so that the new bounds are always valid, then narrow
                    sl.min, sl.max = min(sl.min, lo), max(sl.max, hi)
                sl.value = period
                if lo is not None:
                    sl.min, sl.max = lo, hi
                    sl.step = step
        finally:
            self._updating = False

    def _on_segment(self, change):
        n = change["new"]
        lo, hi = _r(self._rows[n].start_dday), _r(self._rows[n].end_dday)
        self._set_slider(self._periods[n], lo, hi, self._step(self._rows[n]))
        self.refused = ""
        self.update()

    def _on_range(self, change):
        if self._updating:
            return
        n = self.controls["segment"].value
        t0, t1 = (_r(v) for v in change["new"])
        fit, why, caught = self._try_fit((t0, t1))
        if why:
            old = self._periods[n]
            self.refused = (f"period dday {t0:.4f}–{t1:.4f} refused: {why}; "
                            f"segment {n} keeps dday {old[0]:.4f}–{old[1]:.4f}")
            self._set_slider(old)
            self._show()
            return
        self.refused = ""
        self._periods[n] = (t0, t1)
        self._fits[n] = (fit, caught)
        self.update()

    def _try_fit(self, period):
        """(fit, reason for refusing or "", warning texts) for a period (t0, t1)."""
        t0, t1 = period
        if not t1 > t0:
            return None, "the period is empty (both ends at the same time)", []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                fit = fit_displacement(self._cruise, (t0, t1), **self._fit_kw)
            except InsufficientDataError as err:
                return None, f"it cannot be fitted ({err})", []
        if fit.n_ensembles < self._min_ensembles:
            return None, (f"{fit.n_ensembles} ensembles, fewer than min_ensembles="
                          f"{self._min_ensembles}"), []
        return fit, "", list(dict.fromkeys(str(w.message) for w in caught))

    @property
    def parameters(self) -> dict:
        """``segment`` (int), ``time_range`` ((t0, t1) decimal days of the current segment) and
        ``segments``: every segment's chosen (accepted) period, a list of (t0, t1) decimal-day
        pairs for :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration` ``segments=``."""
        n = self.controls["segment"].value
        return {"segment": int(n), "time_range": self._periods[n],
                "segments": [self._periods[k] for k in self._rows]}

    @property
    def statistics(self) -> dict:
        """The current refit: ``amplitude``, ``amplitude_se`` (1), ``phase_deg``,
        ``phase_se_deg`` (degrees counter-clockwise), ``rms_2d_m`` (m), ``n_used`` (fixes),
        ``n_ensembles``; NaN and 0 when not even the whole segment can be fitted."""
        f = self.fit
        if f is None:
            return {"amplitude": np.nan, "amplitude_se": np.nan, "phase_deg": np.nan,
                    "phase_se_deg": np.nan, "rms_2d_m": np.nan, "n_used": 0, "n_ensembles": 0}
        return {"amplitude": f.amplitude, "amplitude_se": f.amplitude_se, "phase_deg": f.phase_deg,
                "phase_se_deg": f.phase_se_deg, "rms_2d_m": f.rms_2d_m, "n_used": f.n_used,
                "n_ensembles": f.n_ensembles}

    @property
    def yaml(self) -> str:
        """The YAML snippet to paste into a batch-run configuration."""
        p = {"segments": [list(t) for t in self.parameters["segments"]]}
        return _yaml_snippet("02_bottom_track", p, ["bottom-track periods, decimal days (start, end)"])

    def update(self) -> None:
        """Refit the current period (if not done yet) and redraw."""
        n = self.controls["segment"].value
        if n not in self._fits:
            fit, why, caught = self._try_fit(self._periods[n])
            self._fits[n] = (fit, [why] * bool(why) + caught)
        self.fit, notes = self._fits[n]
        self.message = "; ".join(notes)
        self.n_updates += 1
        self._show()
        if self._render:
            self.figure.clear()
            if self.fit is not None:
                ax = self.figure.add_subplot()
                fit_residuals_figure(self.fit, yearbase=self._yearbase, ax=ax)
                ax.set_xlabel(dday_label(self._yearbase), fontsize=FONT["label"])
                ax.set_ylabel("fit residual [m]", fontsize=FONT["label"])
                # above the UTC clock labels of the top axis (just above the frame it covered
                # the first of them), at the right, clear of the centred date
                ax.legend(fontsize=FONT["legend"], loc="lower right", ncol=4,
                          bbox_to_anchor=(1.0, 1.11), borderaxespad=0.2, frameon=False,
                          title=f"2-D rms {self.fit.rms_2d_m:.1f} m",
                          title_fontsize=FONT["legend"], alignment="right")
                # round UTC clock times, labelled in decimal days (no "+2.848e2" offset)
                ax.xaxis.set_major_locator(MidnightLocator(5))
                ax.xaxis.set_major_formatter(DdayFormatter())
                add_date_axis(ax, self._yearbase, nbins=5)
                self.figure.subplots_adjust(left=0.1, right=0.98, top=0.72, bottom=0.17)
            self._image.value = _png(self.figure, self._pixel_ratio)

    def _show(self) -> None:
        self._refused_html.value = _pre(self.refused, color="#b00020") if self.refused else ""
        self._stats_html.value = _pre(self._stats_text())
        self._yaml_html.value = _pre(self.yaml)

    def _stats_text(self) -> str:
        n = self.controls["segment"].value
        row = self._rows[n]
        t0, t1 = self._periods[n]
        lines = [f"segment {n}, dday {t0:.4f}–{t1:.4f}"]
        f = self.fit
        if f is not None:
            lines.append(f"  refit : A = {f.amplitude:.4f} ± {f.amplitude_se:.4f}, φ = {f.phase_deg:.3f} ± "
                         f"{f.phase_se_deg:.3f}° ({f.se_method} SE), rms {f.rms_2d_m:.1f} m, "
                         f"{f.n_used} fixes, {f.n_ensembles} ensembles")
        lines.append(f"  Table 3: A = {row.fit.amplitude:.4f} ± {row.fit.amplitude_se:.4f}, φ = "
                     f"{row.fit.phase_deg:.3f} ± {row.fit.phase_se_deg:.3f}°, rms {row.fit.rms_2d_m:.1f} m "
                     f"(whole segment)")
        if self.message:
            lines.append(f"  note: {self.message}")
        return "\n".join(lines)

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)


def bottomtrack_editor(cruise, bt, *, render: bool = True,
                       pixel_ratio: float = PIXEL_RATIO) -> BottomTrackEditor:
    """An interactive refit of one bottom-track period at a time.

    Pick a segment, narrow its decimal-day range; a period that is empty, shorter than
    ``min_ensembles`` or unfittable is refused with a visible message (and never reaches the
    YAML). Each accepted change refits with
    :func:`adcpkit.stages.bottomtrack.fit_displacement` (with the method, SE and rejection options of
    `bt`) and shows A, φ, their SEs, the 2-D rms and the residuals, next to the Table 3 values.

    Parameters
    ----------
    cruise : xarray.Dataset
        The cruise `bt` was computed on: normally heading-corrected,
        ``adcpkit.core.rotation.rotate(cruise, dh=result.heading)`` (not ``result.rotated``, which
        is calibrated too). Not modified.
    bt : BottomTrackResult
        Its segment rows give the periods to start from. Not modified.
    render : bool, keyword-only
        Draw the residual figure (default True).
    pixel_ratio : float, keyword-only
        Rendered PNG pixels per displayed pixel (default 2: sharp on HiDPI screens).

    Returns
    -------
    BottomTrackEditor
        ``.widget``, ``.controls``, ``.parameters``, ``.statistics``, ``.yaml``, ``.fit``.
    """
    return BottomTrackEditor(cruise, bt, render=render, pixel_ratio=pixel_ratio)
