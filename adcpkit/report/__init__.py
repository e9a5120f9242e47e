"""Everything that renders a result: figures, tables, CODAS-format text, summaries.

- :mod:`~adcpkit.report.figures`: the cruise-report figures, one module per stage
  (``*_figure`` functions);
- :mod:`~adcpkit.report.tables`: Tables 3 and 4 and the summary table (CSV, Markdown, LaTeX);
- :mod:`~adcpkit.report.codas`: the CODAS-format text files (``ens_hcorr.asc``,
  ``btcaluv.out``, ``.cal``, ``adcpcal.out``, ...);
- :mod:`~adcpkit.report.history`: the calibration history written out (CSV, Markdown,
  netCDF, trend figures);
- :mod:`~adcpkit.report.summary`: one-paragraph text summaries of a cruise and its truth.

The stages never import this package: it reads their result objects.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "markdown_table": "tables", "latex_table": "tables", "table3": "tables", "table4": "tables",
    "cruise_summary": "summary", "format_estimate": "summary", "write_history": "history",
}, submodules=("figures", "tables", "codas", "history", "summary"))
