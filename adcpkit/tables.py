"""Rendering of report tables (Table 3, Table 4, cross-cruise summaries).

Tables are pandas DataFrames; they render to CSV and LaTeX with pandas itself and to Markdown
with :func:`markdown_table`, which needs no ``tabulate``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

__all__ = ["markdown_table"]


def markdown_table(df: pd.DataFrame, formats: Mapping[str, str] | None = None, *,
                   index: bool = True, default_format: str = "{:g}",
                   align: Mapping[str, str] | None = None) -> str:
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
    return "\n".join(lines) + "\n"
