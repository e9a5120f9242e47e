"""Report tables: [P10] Table 3 (bottom track) and Table 4 (water track), and the summary table.

Tables are pandas DataFrames built from the result objects; they render to CSV with pandas, to
Markdown with :func:`markdown_table` (no ``tabulate`` needed) and to pdflatex-safe LaTeX with
:func:`latex_table`.

- :func:`table3`, :func:`table3_markdown`, :func:`table3_latex`: Table 3 at full precision
  from a :class:`~adcpkit.stages.bottomtrack.BottomTrackResult` (the CSV, Markdown and LaTeX of
  ``tables/table3.*`` have the same columns, :func:`table3_text`); :func:`table3_report`: a
  compact "value ± SE" version for a report page.
- :func:`table4`: Table 4 from the water-track results (heading-corrected, and with no heading
  correction: gyro only);
  :func:`table4_markdown` renders it with :data:`TABLE4_FORMATS` and its notes;
  :func:`table4_report`: "value ± SE" text for a report.
- :func:`summary_table`: the final values of a run (``summary.json``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np
import pandas as pd

__all__ = ["markdown_table", "format_value_se", "se_decimals", "table3", "table3_text", "table3_markdown",
           "table3_latex", "TABLE3_CAPTION", "TABLE4_CAPTION", "GYRO_ONLY", "GYRO_ONLY_ROW",
           "table3_report", "table4", "table4_markdown", "table4_report", "latex_text", "latex_table",
           "latex_document", "summary_table", "MIN_TREND_DAYS", "TABLE3_FORMATS", "TABLE4_COLUMNS",
           "TABLE4_FORMATS"]


def markdown_table(df: pd.DataFrame, formats: Mapping[str, str] | None = None, *,
                   index: bool = True, default_format: str = "{:g}",
                   align: Mapping[str, str] | None = None, notes: bool = False) -> str:
    """Render a DataFrame as a GitHub-flavoured Markdown pipe table.

    Parameters
    ----------
    df : pandas.DataFrame
        Table to render.
    formats : mapping of column name to format string, optional
        e.g. ``{"mean A": "{:.4f}"}``; other float columns use `default_format`; NaN prints
        as "nan".
    index : bool, keyword-only
        Include the index as the first column (default True).
    default_format : str, keyword-only
        Format of float cells without an entry in `formats`.
    align : mapping of column name to "left" or "right", keyword-only
        Column alignment (default: none given).
    notes : bool, keyword-only
        Print ``df.attrs["notes"]`` (row → text: why an SE is withheld, as :func:`table4`
        records) as a list under the table (default False).
    """
    fmts = dict(formats or {})
    align = dict(align or {})

    def cell(col, v):
        if isinstance(v, (float, np.floating)):
            if not np.isfinite(v):
                return "nan"
            return fmts.get(col, default_format).format(v)
        if col in fmts and isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return fmts[col].format(v)
        return str(v).replace("|", "\\|")

    head = ([str(df.index.name or "")] if index else []) + [str(c) for c in df.columns]
    rules = ([""] if index else []) + [{"left": ":---", "right": "---:"}.get(align.get(c, ""), "---")
                                        for c in df.columns]
    rules = ["---" if r == "" else r for r in rules]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(rules) + "|"]
    for key, row in df.iterrows():
        cells = ([str(key)] if index else []) + [cell(c, row[c]) for c in df.columns]
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    row_notes = (df.attrs.get("notes") or {}) if notes else {}
    if row_notes:
        text += "\n" + "".join(f"- {row}: {note}\n" for row, note in row_notes.items())
    return text


# --------------------------------------------------------------------------------------------
# numbers as text: the precision follows the SE
# --------------------------------------------------------------------------------------------

MIN_TREND_DAYS = 10.0
"""Shortest cruise (days) for which Table 4 shows the 30-day trends."""


def se_decimals(se: float, *, digits: int = 2) -> int:
    """Decimals that show `digits` significant digits of `se` (>= 0; 4 when `se` is not a
    positive finite number)."""
    if not (np.isfinite(se) and se > 0):
        return 4
    return max(0, digits - 1 - int(np.floor(np.log10(abs(float(se))))))


def format_value_se(value: float, se: float, *, digits: int = 2) -> tuple[str, str]:
    """A value and its SE as text: two significant digits of the SE, the value to the same
    decimal; an SE is never printed as zero (0.00071, not 0.0007 or 0.0000).

    Parameters
    ----------
    value : float
        Estimate, in its units.
    se : float
        Its standard error, same units; NaN prints as "nan", exactly 0 as "0".
    digits : int, keyword-only
        Significant digits of the SE (default 2).

    Examples
    --------
    >>> format_value_se(0.991463, 0.000709)
    ('0.99146', '0.00071')
    >>> format_value_se(2.4939, 0.04396)
    ('2.494', '0.044')
    >>> format_value_se(37.69, 12.3)
    ('38', '12')
    """
    if not np.isfinite(value):
        return "nan", ("nan" if not np.isfinite(se) else f"{se:.{se_decimals(se, digits=digits)}f}")
    if not np.isfinite(se):
        return f"{value:.4f}", "nan"
    if se == 0:
        return f"{value:.4f}", "0"
    nd = se_decimals(se, digits=digits)
    # rounding can carry the SE to one more digit (0.0996 -> 0.10): keep two significant digits
    s = f"{se:.{nd}f}"
    if nd > 0 and len(s.replace(".", "").lstrip("0")) > digits:
        nd -= 1
        s = f"{se:.{nd}f}"
    return f"{value:.{nd}f}", s


def _pm(value, se) -> str:
    v, s = format_value_se(float(value), float(se))
    return f"{v} ± {s}"



# --------------------------------------------------------------------------------------------
# Table 3 (bottom track) and Table 4 (water track) at full precision
# --------------------------------------------------------------------------------------------

GYRO_ONLY = "no heading correction (gyro only)"
"""What the "gyro only" columns and rows hold: the same fit on the cruise without the heading
correction (the data-acquisition system's gyro heading), [P10]'s bracketed numbers. Not to be
confused with the final rotation by A·e^{iφ}, which no table value has had."""

GYRO_ONLY_ROW = f"all, {GYRO_ONLY}"
"""The third row of :func:`table4` ([P10]: "all, no rotat.")."""

TABLE3_CAPTION = ("Table 3. Bottom-track calibration per segment and attitude-only sub-period: scale factor "
                  "A (multiplies the measured velocity) and misalignment φ (degrees counter-clockwise, gyro "
                  "to transducer) with their standard errors, and the 2-D rms of the fit residuals. The "
                  f"(gyro only) columns: the same fits with {GYRO_ONLY}.")
"""Caption of Table 3 for a report."""

TABLE4_CAPTION = ("Table 4. Water-track calibration: mean A (multiplies the measured velocity) and φ (degrees "
                  "counter-clockwise) of the edited points with their standard errors, the scatter (std) and "
                  "the trends over 30 days; n of N: points kept by the editing of all found. Rows: all "
                  f"points; points without attitude gaps; all points with {GYRO_ONLY}.")
"""Caption of Table 4 for a report."""

TABLE3_FORMATS = {
    "start dday": "{:.6f}", "amplitude": "{:.4f}", "phase (deg)": "{:.3f}",
    "SE amplitude": "{:.4f}", "SE phase (deg)": "{:.3f}", "SE amplitude (white)": "{:.4f}",
    "SE phase (white, deg)": "{:.3f}", "residual (m)": "{:.1f}", "amplitude (gyro only)": "{:.4f}",
    "phase (gyro only, deg)": "{:.3f}", "residual (gyro only, m)": "{:.1f}",
}
"""Number formats of the :func:`table3` columns in Markdown and LaTeX (:func:`table3_text`)."""

TABLE4_COLUMNS = ("n", "N", "n of N", "mean A", "SE A", "mean φ", "SE φ", "std A", "std φ",
                  "slope A (30 d)", "SE slope A (30 d)", "slope φ (30 d)", "SE slope φ (30 d)")
"""Columns of :func:`table4`."""

TABLE4_FORMATS = {"mean A": "{:.4f}", "SE A": "{:.5f}", "mean φ": "{:.3f}", "SE φ": "{:.3f}",
                  "std A": "{:.4f}", "std φ": "{:.3f}", "slope A (30 d)": "{:.4f}",
                  "SE slope A (30 d)": "{:.4f}", "slope φ (30 d)": "{:.3f}",
                  "SE slope φ (30 d)": "{:.3f}"}
"""Number formats of the :func:`table4` columns in Markdown."""


def _ensemble_length_label(seconds: float) -> str:
    """"5 min" for a whole number of minutes (within 2 %), else "90 s" (Table 3)."""
    if np.isfinite(seconds) and abs(seconds / 60 - round(seconds / 60)) < 0.02 and seconds >= 60:
        return f"{round(seconds / 60):d} min"
    return f"{seconds:.0f} s"


def table3(bt, *, attitude_label: str = "attitude") -> pd.DataFrame:
    """The [P10] Table 3: one row per segment and attitude-only sub-period.

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    attitude_label : str, keyword-only
        Label printed for attitude-only rows ([P10] prints "Ashtech").

    Returns
    -------
    pandas.DataFrame
        Columns ``segment``, ``start dday`` (days), ``n ensembles``, ``ensemble length``
        ("5 min"), ``amplitude``, ``phase (deg)`` (CCW), ``SE amplitude``, ``SE phase (deg)``
        (by ``thresholds["se"]``, default AR(1)-inflated), ``SE amplitude (white)``,
        ``SE phase (white, deg)``, ``residual (m)`` (2-D rms), ``heading correction``,
        ``amplitude (gyro only)``, ``phase (gyro only, deg)``, ``residual (gyro only, m)`` (the
        same fit with no heading correction, :data:`GYRO_ONLY`); ``attrs`` ``se`` and ``method``
        (of the fits) and ``caption`` (:data:`TABLE3_CAPTION`).
    """
    rows = []
    for f in bt.fits:
        src = attitude_label if f.heading_source == "attitude" else f.heading_source
        rows.append({
            "segment": f.segment, "start dday": f.start_dday, "n ensembles": f.n_ensembles,
            "ensemble length": _ensemble_length_label(f.ensemble_seconds),
            "amplitude": f.fit.amplitude, "phase (deg)": f.fit.phase_deg,
            "SE amplitude": f.fit.amplitude_se, "SE phase (deg)": f.fit.phase_se_deg,
            "SE amplitude (white)": f.fit.amplitude_se_white,
            "SE phase (white, deg)": f.fit.phase_se_deg_white,
            "residual (m)": f.fit.rms_2d_m, "heading correction": src,
            "amplitude (gyro only)": f.fit_unrotated.amplitude,
            "phase (gyro only, deg)": f.fit_unrotated.phase_deg,
            "residual (gyro only, m)": f.fit_unrotated.rms_2d_m,
        })
    df = pd.DataFrame(rows)
    df.attrs["se"] = bt.thresholds.get("se")
    df.attrs["method"] = bt.thresholds.get("method")
    df.attrs["caption"] = TABLE3_CAPTION
    return df


def table3_text(bt, *, attitude_label: str = "attitude") -> pd.DataFrame:
    """:func:`table3` with its numbers as text (:data:`TABLE3_FORMATS`): the same columns as the
    CSV, for the Markdown and LaTeX files of ``tables/table3.*``.

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    attitude_label : str, keyword-only
        Label printed for attitude-only rows.
    """
    df = table3(bt, attitude_label=attitude_label)
    out = df.astype(object).copy()
    for c in df.columns:
        fmt = TABLE3_FORMATS.get(c)
        if fmt is not None:
            out[c] = [("nan" if not np.isfinite(v) else fmt.format(v)) for v in df[c].astype(float)]
        else:
            out[c] = df[c].astype(str)
    out.attrs = dict(df.attrs)
    return out


def table3_markdown(bt, *, attitude_label: str = "attitude") -> str:
    """:func:`table3` as a GitHub-flavoured Markdown pipe table (:data:`TABLE3_FORMATS`).

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    attitude_label : str, keyword-only
        Label printed for attitude-only rows.
    """
    df = table3_text(bt, attitude_label=attitude_label)
    align = {c: "left" if c in ("ensemble length", "heading correction") else "right" for c in df.columns}
    return markdown_table(df, index=False, default_format="{}", align=align)


def table3_latex(bt, *, attitude_label: str = "attitude", caption: str | None = None) -> str:
    """:func:`table3` as a booktabs LaTeX ``tabular`` that pdflatex compiles (the columns of the
    CSV, :func:`table3_text`; a proper minus sign). For a page-wide report table use
    ``latex_table(table3_report(bt))``.

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    attitude_label : str, keyword-only
        Label printed for attitude-only rows.
    caption : str, keyword-only
        Wrap it in a ``table`` float with this caption (e.g. :data:`TABLE3_CAPTION`).
    """
    df = table3_text(bt, attitude_label=attitude_label)
    align = {c: "l" if c in ("ensemble length", "heading correction") else "r" for c in df.columns}
    return latex_table(df, caption=caption, align=align)


def _table4_row(r) -> dict:
    return {"n": r.n_used, "N": r.n_total, "n of N": f"{r.n_used} of {r.n_total}",
            "mean A": r.amplitude, "SE A": r.amplitude_se, "mean φ": r.phase_deg,
            "SE φ": r.phase_se_deg, "std A": r.amplitude_std, "std φ": r.phase_std_deg,
            "slope A (30 d)": r.amplitude_slope_30d, "SE slope A (30 d)": r.amplitude_slope_30d_se,
            "slope φ (30 d)": r.phase_slope_30d_deg, "SE slope φ (30 d)": r.phase_slope_30d_se_deg}


def table4(rotated, unrotated=None, *, source_max: int = 1) -> pd.DataFrame:
    """[P10] Table 4 as a DataFrame (method notes §5.8).

    Rows: "all points" (`rotated`), "no attitude gaps" (`rotated` restricted to events whose
    window has no ensemble with a heading-correction source above `source_max`, then edited
    afresh, as [P10]: 155 of 172), :data:`GYRO_ONLY_ROW` (`unrotated`, when given: the cruise
    with no heading correction, [P10]'s "all, no rotat."). Columns
    :data:`TABLE4_COLUMNS`: counts, means and their SE, std (N − 1), 30-day slopes (30 × the
    per-day ``np.polyfit`` slope) and their SE; A dimensionless, φ degrees counter-clockwise.
    Render with ``to_csv``, :func:`table4_markdown` or :func:`table4_report`. An SE that cannot
    be honest is NaN; ``attrs["notes"]`` (row → text) says why, and :func:`table4_markdown`
    prints those notes under the table.

    Parameters
    ----------
    rotated : WaterTrackResult
        Result on the heading-corrected cruise (all points), from
        :func:`adcpkit.stages.watertrack.watertrack_calibration`.
    unrotated : WaterTrackResult, optional
        Result on the cruise with no heading correction (gyro only).
    source_max : int, keyword-only
        Worst source flag allowed in the "no attitude gaps" row (default 1: attitude or
        interpolated).
    """
    nog = rotated.subset(source_max=source_max, label="no attitude gaps")
    rows = {"all points": _table4_row(rotated), "no attitude gaps": _table4_row(nog)}
    notes = {"all points": rotated.notes, "no attitude gaps": nog.notes}
    if unrotated is not None:
        rows[GYRO_ONLY_ROW] = _table4_row(unrotated)
        notes[GYRO_ONLY_ROW] = unrotated.notes
    df = pd.DataFrame.from_dict(rows, orient="index")[list(TABLE4_COLUMNS)]
    df.index.name = "description"
    df.attrs["notes"] = {k: "; ".join(v) for k, v in notes.items() if v}
    df.attrs["units"] = {"A": "1 (multiplies the measured velocity)",
                         "φ": "degrees counter-clockwise, gyro to transducer",
                         "slope": "change over 30 days (30 x per-day linear trend)"}
    df.attrs["caption"] = TABLE4_CAPTION
    return df


def table4_markdown(t4: pd.DataFrame, formats: Mapping[str, str] | None = None, *, index: bool = True) -> str:
    """:func:`table4` as a Markdown pipe table with :data:`TABLE4_FORMATS`, its notes (why an
    SE is withheld) listed under it.

    Parameters
    ----------
    t4 : pandas.DataFrame
        From :func:`table4`.
    formats : mapping of column name to format string, optional
        Overrides of :data:`TABLE4_FORMATS`.
    index : bool, keyword-only
        Include the index (the row description) as the first column (default True).
    """
    return markdown_table(t4, {**TABLE4_FORMATS, **(formats or {})}, index=index, notes=True)


# --------------------------------------------------------------------------------------------
# report tables: "value ± SE" text, precision following the SE
# --------------------------------------------------------------------------------------------

def table3_report(bt, *, full: bool = False) -> pd.DataFrame:
    """Table 3 for a report: estimates as "value ± SE" with the precision of their SE.

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    full : bool, keyword-only
        All columns (white-noise SEs and the residual without heading correction as well);
        default False: the compact table that fits a page (segment, period, ensembles, heading
        source, A, φ with their SEs, rms, and φ with no heading correction, gyro only).

    Returns
    -------
    pandas.DataFrame
        Text cells (already formatted), a default RangeIndex (not part of the table). A is
        dimensionless, φ in degrees counter-clockwise, rms the 2-D residual in m.
    """
    rows = []
    for f in bt.fits:
        att = f.kind == "attitude"
        row = {"segment": f"{f.segment} (attitude part)" if att else str(f.segment),
               "start dday": f"{f.start_dday:.3f}", "end dday": f"{f.end_dday:.3f}",
               "n ens.": str(f.n_ensembles), "dh source": f.heading_source,
               "A": _pm(f.fit.amplitude, f.fit.amplitude_se),
               "φ (deg)": _pm(f.fit.phase_deg, f.fit.phase_se_deg),
               "rms (m)": f"{f.fit.rms_2d_m:.1f}",
               "φ (gyro only, deg)": _pm(f.fit_unrotated.phase_deg, f.fit_unrotated.phase_se_deg)}
        if full:
            row.update({
                "ensemble length": _ensemble_length_label(f.ensemble_seconds),
                "SE A (white)": format_value_se(f.fit.amplitude, f.fit.amplitude_se_white)[1],
                "SE φ (white, deg)": format_value_se(f.fit.phase_deg, f.fit.phase_se_deg_white)[1],
                "A (gyro only)": _pm(f.fit_unrotated.amplitude, f.fit_unrotated.amplitude_se),
                "rms (gyro only, m)": f"{f.fit_unrotated.rms_2d_m:.1f}"})
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["caption"] = TABLE3_CAPTION
    return out


def table4_report(t4: pd.DataFrame, *, duration_days: float | None = None) -> pd.DataFrame:
    """Table 4 for a report: "value ± SE" with the precision of the SE; the 30-day trends only
    for a cruise of at least :data:`MIN_TREND_DAYS` days.

    Parameters
    ----------
    t4 : pandas.DataFrame
        :func:`table4` (index: row description).
    duration_days : float, keyword-only
        Length of the cruise, days (default: the trends are shown).

    Returns
    -------
    pandas.DataFrame
        Text cells with the description as the first column; A dimensionless, φ in degrees
        counter-clockwise. An SE the water track withheld reads "(no SE)"; why is in
        ``attrs["notes"]`` (row → text, from `t4`).
    """
    show_trend = duration_days is None or duration_days >= MIN_TREND_DAYS

    def pm(value, se):  # a withheld SE (NaN, the water track's notes say why) is said, not "± nan"
        return _pm(value, se) if not (np.isfinite(value) and np.isnan(se)) else f"{value:.4f} (no SE)"

    rows = []
    for desc, r in t4.iterrows():
        row = {"selection": str(desc), "n of N": f"{int(r['n'])} of {int(r['N'])}",
               "A": pm(r["mean A"], r["SE A"]), "φ (deg)": pm(r["mean φ"], r["SE φ"]),
               "std A": f"{r['std A']:.{se_decimals(r['SE A'])}f}",
               "std φ (deg)": f"{r['std φ']:.{se_decimals(r['SE φ'])}f}"}
        if show_trend:
            row["A trend (30 d)"] = pm(r["slope A (30 d)"], r["SE slope A (30 d)"])
            row["φ trend (30 d, deg)"] = pm(r["slope φ (30 d)"], r["SE slope φ (30 d)"])
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["notes"] = dict(t4.attrs.get("notes") or {})
    return out


# --------------------------------------------------------------------------------------------
# LaTeX that compiles with pdflatex + booktabs
# --------------------------------------------------------------------------------------------

_LATEX_TEXT = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
               "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}
_LATEX_SYMBOLS = {"φ": r"$\varphi$", "±": r"$\pm$", "–": "--", "−": "$-$", "°": r"$^\circ$",
                  "≤": r"$\le$", "≥": r"$\ge$", "²": r"$^2$", "·": r"$\cdot$"}


_SIGN = re.compile(r"(?<![\w.)\]])-(?=\.?\d)")


def latex_text(text: str) -> str:
    """Plain text as pdflatex-safe LaTeX: special characters escaped, φ as ``$\\varphi$``,
    ± as ``$\\pm$``, the minus sign of a number (``-0.0016``, ``−0.0016``) as ``$-$`` (a
    hyphen elsewhere: ``2024-01-01``, ``5-20``, ``dh-source`` stay as they are); no Unicode left
    that pdflatex cannot typeset."""
    out = _SIGN.sub("−", str(text))
    out = "".join(_LATEX_TEXT.get(ch, ch) for ch in out)
    for sym, tex in _LATEX_SYMBOLS.items():
        out = out.replace(sym, tex)
    return out.replace("$$", "")  # adjacent math (e.g. "$\pm$$-$") joins into one


def latex_table(df: pd.DataFrame, *, caption: str | None = None, label: str | None = None,
                align: Mapping[str, str] | None = None) -> str:
    """A DataFrame of (formatted) cells as a booktabs ``tabular`` (no index column, no
    index-name row); needs ``\\usepackage{booktabs}``.

    Parameters
    ----------
    df : pandas.DataFrame
        Table to render; cells are printed as text (format numbers first, e.g. with
        :func:`table3_report`).
    caption, label : str, keyword-only
        When given, the tabular is wrapped in a ``table`` float with them.
    align : mapping of column name to "l", "r" or "c", keyword-only
        Column alignment (default: "l" for the first column, "r" for the others).
    """
    align = dict(align or {})
    spec = "".join(align.get(c, "l" if i == 0 else "r") for i, c in enumerate(df.columns))
    lines = [rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
             " & ".join(latex_text(c) for c in df.columns) + r" \\", r"\midrule"]
    for _, row in df.iterrows():
        lines.append(" & ".join(latex_text("" if _isnan(v) else v) for v in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    body = "\n".join(lines) + "\n"
    if caption is None and label is None:
        return body
    head = [r"\begin{table}[htbp]", r"\centering", r"\small"]
    if caption is not None:
        head.append(rf"\caption{{{latex_text(caption)}}}")
    if label is not None:
        head.append(rf"\label{{{label}}}")
    return "\n".join(head) + "\n" + body + r"\end{table}" + "\n"


def _isnan(v) -> bool:
    return isinstance(v, (float, np.floating)) and not np.isfinite(v)


def latex_document(*tables: str) -> str:
    """A minimal pdflatex document around LaTeX tables (for checking that they compile)."""
    return ("\\documentclass{article}\n\\usepackage[T1]{fontenc}\n\\usepackage{booktabs}\n"
            "\\usepackage[margin=2cm,landscape]{geometry}\n\\begin{document}\n"
            + "\n\\bigskip\n".join(tables) + "\\end{document}\n")


def summary_table(summary: Mapping) -> pd.DataFrame:
    """The final values of a run (``summary.json``) as a small table for the notebook: the
    calibration, the check on the rotated cruise and the combination test.

    Parameters
    ----------
    summary : mapping
        ``stage_final_rotation(...)["summary"]`` (A dimensionless, φ in degrees).
    """
    s = summary
    rows = [("calibration (applied)", _pm(s["amplitude"], s["amplitude_se"]),
             _pm(s["phase_deg"], s["phase_se_deg"]),
             f"A from {s.get('amplitude_source', '?')}; φ from {', '.join(s.get('phase_sources', []))}"),
            ("check: rotated cruise", _pm(s["check_amplitude"], s["check_amplitude_se"]),
             _pm(s["check_phase_deg"], s["check_phase_se_deg"]), "expected 1 and 0"),
            ("water-track points", f"{s.get('n_wt_used', 0)} of {s.get('n_wt_total', 0)}", "",
             "BT/WT phases consistent" if s.get("combination_consistent")
             else f"BT/WT phases inconsistent (p = {s.get('combination_p_value', float('nan')):.2g})")]
    return pd.DataFrame(rows, columns=["", "A", "φ (deg)", "note"])
