"""Everything that renders a result: tables, figures, summaries, CODAS-format text.

- :mod:`~adcpkit.report.tables`: Tables 3 and 4 and the summary table (CSV, Markdown, LaTeX);
- :mod:`~adcpkit.report.plot`: the cruise-report figures;
- :mod:`~adcpkit.report.summary`: one-paragraph text summaries of a cruise and its truth.

The stages never import this package: it reads their result objects.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "markdown_table": "tables", "latex_table": "tables", "cruise_summary": "summary",
    "format_estimate": "summary",
}, submodules=("tables", "plot", "summary"))
